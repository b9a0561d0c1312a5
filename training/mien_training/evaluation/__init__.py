"""Evaluation of generative face models, thesis §5.4.3-5.4.5 (``python -m mien_training.gan.evaluate``).

One metric per module, all through the :class:`face_models.FaceModel` interface:
``face_models`` (GAN / MAE bundle / additive linear adapters, normalized <-> raw codes),
``render`` (normal-direction renders), ``embedding`` (triplet-loss identity / expression nets,
thresholds), ``decoupling_embedding``, ``decoupling_ground_truth``, ``diversity``,
``specificity``, ``landmark_fit`` (eq. 5.13), ``off_manifold``, ``code_leakage``, ``nearest_label``;
``goals`` holds the thresholds; ``data`` loads the corpus. Shipped bundles are read through
``mien_training.bundles``; the command that writes the table is ``mien_training.gan.evaluate``.
"""
