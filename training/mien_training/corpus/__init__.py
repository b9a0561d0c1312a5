"""Synthetic 3D face corpus from the ICT Face Model, for the multilinear autoencoder (MAE).

Call::

    from mien_training.config import CorpusConfig
    from mien_training.corpus import build_corpus

    corpus = build_corpus(config=CorpusConfig())          # full corpus (cached on disk)
    corpus = build_corpus(config=CorpusConfig.small())    # tiny one for tests

``build_corpus`` builds once (11 minutes for the full corpus on 2 shared cores, about 2.6 s
per identity for the deformation transfer) and afterwards loads from
``training/.cache/corpus-<hash>/`` in about 2 s; ``vertices`` is then a read-only
``np.memmap`` (copy slices with ``np.asarray(corpus.vertices[idx])``).

What a :class:`Corpus` holds (N samples, n = 9409 vertices, K identities):

* ``template``: ``positions`` (n, 3) float32 mm (generic ICT neutral, model frame),
  ``triangles`` (m, 3) int32 (18,461 triangles of the face area), ``uvs`` (n, 2) float32,
  ``landmarks`` (68,) int32 (Multi-PIE order, all inside the evaluation region),
  ``eval_vertex_count`` = 6706 (narrow face: vertices 0..6705).
* ``vertices`` (N, n, 3) float32 mm, rigidly aligned (GPA on skull vertices) into the model
  frame: +y up, +z out of the face, origin at the template centroid.
* ``identity_id`` (N,) int32 -> ``identity_codes`` (K, 100) ICT identity weights ~ N(0, I);
  ``identity_weights`` (N, 100) is the same per sample (ground truth for decoupling).
* ``expression_label`` (N,) int32 -> ``expression_names`` (92 names) or -1 = unlabelled:
  labels 0..24 are the tensor expressions ``neutral, anger_1..anger_4, disgust_1.., fear_..,
  happiness_.., sadness_.., surprise_1..surprise_4`` (intensity 1 = weakest), 25..77 are
  ``arkit:<unit>`` (single ICT units at ``SampleConfig.arkit_intensity``), 78..91 are
  ``viseme:<name>`` (14 visemes; sil == neutral).
* ``emotion`` (N,) int8 index into ``expressions.EMOTIONS`` (neutral + 6) for emotion
  samples, else -1; ``intensity`` (N,) int8 1..4 (0 for neutral / others). The thesis
  labels only the highest intensity for Bu3+Bosph: use ``emotion`` + ``intensity == 4``.
* ``kind`` (N,) str 'tensor' | 'arkit' | 'viseme' | 'mixture' (mixtures are unlabelled);
  ``split`` (N,) str 'train' | 'val' | 'test', by identity (``identity_split`` per identity).
* ``expression_weights`` (N, 53) float32: the ICT unit weights that generated the sample
  (through the identity's transferred rig, see below); ``arkit_names`` their order;
  ``arkit_units`` (53, n, 3) the generic ICT unit deltas in mm.
* ``tensor`` (n_id_train, 25, n, 3): the complete identity x expression tensor of the
  tensor-train identities (a view of the first rows of ``vertices``; expression axis =
  labels 0..24), ``tensor_identity_ids`` their identity ids. For HOSVD initialisation.
* ``indices(split=, kind=, labeled=)`` selects sample indices; ``stats`` holds sizes,
  interaction magnitudes, GPA residuals, bounding boxes and timings.

Sizes of the default config (see ``config.CorpusConfig``): 230 identities (100 tensor-train,
10 val, 20 test, 100 extra train outside the tensor), 8530 samples, 963 MB of vertices.

Identity-dependent expressions: each of the 53 ICT units is transferred onto each identity by
deformation transfer (``transfer.py``), so a sample is ``neutral(a) + sum_j b_j D_j(a)`` with
``D_j(a)`` depending on the identity. How large that interaction is, is in
``stats["interaction"]`` and ``training/reports/corpus.md``.

Modules: ``ict`` (loader), ``template``, ``expressions`` (emotion recipes, AU rationale,
mixtures), ``visemes``, ``transfer`` (deformation transfer), ``align`` (Kabsch, GPA),
``split`` (identities), ``build`` (this pipeline, cache; ``python -m
mien_training.corpus.build``).
"""

from .build import KINDS, Corpus, build_corpus, expression_label_names, plan_samples
from .expressions import EMOTION_RECIPES, EMOTIONS
from .ict import IctModel, load_ict
from .template import Template, make_template
from .visemes import VISEME_NAMES, VISEME_RECIPES

__all__ = ["build_corpus", "Corpus", "Template", "KINDS", "EMOTIONS", "EMOTION_RECIPES", "VISEME_NAMES",
           "VISEME_RECIPES", "IctModel", "load_ict", "make_template", "plan_samples", "expression_label_names"]
