"""Evaluation of the face models: one implementation per metric.

The MAE's (thesis §3.4.3, ``python -m mien_training.mae.evaluate``): ``generalization``,
``specificity`` (one nearest-training-face search, ``TrainingIndex``, for every model),
``priors`` (medoid priors), ``transfer`` (expression transfer). The generative comparison of
thesis §5.4.3-5.4.5 (``python -m mien_training.gan.evaluate``), through the
:class:`face_models.FaceModel` interface:
``face_models`` (GAN / MAE bundle / additive linear adapters, normalized <-> raw codes),
``render`` (normal-direction renders), ``embedding`` (triplet-loss identity / expression nets,
thresholds), ``decoupling_embedding``, ``decoupling_ground_truth``, ``diversity``,
``specificity``, ``landmark_fit`` (eq. 5.13), ``off_manifold``, ``code_leakage``, ``nearest_label``;
``goals`` holds the thresholds; ``data`` loads the corpus. Shipped bundles are read through
``mien_training.bundles``; the command that writes the table is ``mien_training.gan.evaluate``.
"""
