"""What the MAE training and evaluation need from the face corpus (``mien_training.corpus``).

``load_mae_data`` loads (or builds) the corpus of the default or the small ``CorpusConfig``
and views it as ``MaeData``: vertices (N, n, 3) mm, per-sample identity / expression /
emotion labels and split, the complete identity x expression tensor of the training
identities, the template mesh and the ICT ARKit units. ``MaeData.render_pool`` renders the
encoder's input pool (``heightmap_pool``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..cached_corpus import load_cached_corpus
from ..config import CorpusConfig, HeightmapSpec, config_to_dict
from ..heightmap import DEFAULT_HEIGHTMAP_SPEC
from .heightmap_pool import build_pool

__all__ = ["MaeData", "load_mae_data"]


@dataclass
class MaeData:
    source: str                      # "mien_training.corpus"
    template_vertices: np.ndarray    # (n, 3) mm (neutral mean face of the ICT model)
    triangles: np.ndarray            # (T, 3) int
    uvs: np.ndarray                  # (n, 2) one vt per vertex
    landmarks: np.ndarray            # (68,) vertex indices
    eval_vertices: int               # evaluation region = vertices 0..eval_vertices-1
    vertices: np.ndarray             # (N, n, 3) float32 mm
    identity: np.ndarray             # (N,) int identity index (global)
    expression: np.ndarray           # (N,) int expression label, -1 = unlabelled
    split: np.ndarray                # (N,) str: "train" | "val" | "test"
    expression_names: list[str]      # names of the labelled expressions (index = label)
    emotion: np.ndarray              # (N,) int in 0..6 at apex intensity (or neutral), else -1
    tensor: np.ndarray               # (n_id_train, n_exp, n, 3) complete tensor of training identities
    tensor_identities: np.ndarray    # (n_id_train,) identity index of each tensor row
    arkit_names: list[str]
    arkit_units: np.ndarray          # (53, n, 3) mm: ICT expression mode at weight 1 (offset)
    settings: dict                   # {"corpus_config": the corpus config as a dict}
    tensor_expression: np.ndarray    # (N,) index on the tensor's expression axis, -1 if none
    identity_label: np.ndarray       # (N,) identity label for the latent loss (-1 = none)
    heightmap_spec: HeightmapSpec    # the corpus' heightmap window (heightmap.DEFAULT_HEIGHTMAP_SPEC)
    emotion_class: np.ndarray        # (N,) 0..6 emotion of the sample at any intensity, -1 if none
    intensity: np.ndarray            # (N,) emotion intensity in (0, 1] (0 for neutral / none)
    expression_weights: np.ndarray   # (N, 53) the ARKit weights of each sample (its exact expression code)
    corpus: object                   # the ``corpus.Corpus`` itself (rigs: ``corpus.rigs.identity_rigs``)

    def render_pool(self, idx, *, copies: int, spec: HeightmapSpec, seed: int, log=None) -> np.ndarray:
        """(len(idx), copies, R, R) uint16 heightmaps: copy 0 clean, the others augmented."""
        return build_pool(self.vertices, self.triangles, np.asarray(idx), copies=copies, spec=spec, seed=seed, log=log)


def load_mae_data(*, small: bool = False) -> MaeData:
    """MaeData view of the cached (else built) corpus of ``CorpusConfig()`` or ``CorpusConfig.small()``."""
    from ..corpus import build_corpus

    cfg = CorpusConfig.small() if small else CorpusConfig()
    c = load_cached_corpus(cfg) or build_corpus(config=cfg)
    tpl = c.template
    n_t = c.tensor_expression_count
    lab = np.asarray(c.expression_label)
    emo = np.asarray(c.emotion).astype(np.int64)
    return MaeData(
        source="mien_training.corpus", template_vertices=np.asarray(tpl.positions, np.float32),
        triangles=np.asarray(tpl.triangles, np.int64), uvs=np.asarray(tpl.uvs, np.float64),
        landmarks=np.asarray(tpl.landmarks, np.int64), eval_vertices=int(tpl.eval_vertex_count),
        vertices=c.vertices, identity=np.asarray(c.identity_id, np.int64), expression=lab.astype(np.int64),
        split=np.asarray(c.split).astype(str), expression_names=list(c.expression_names),
        emotion=np.where((emo == 0) | ((emo > 0) & (np.asarray(c.intensity) == 4)), emo, -1),
        tensor=c.tensor, tensor_identities=np.asarray(c.tensor_identity_ids, np.int64),
        arkit_names=list(c.arkit_names), arkit_units=c.arkit_units, settings={"corpus_config": config_to_dict(cfg)},
        tensor_expression=np.where((lab >= 0) & (lab < n_t), lab, -1), identity_label=np.asarray(c.identity_id, np.int64),
        heightmap_spec=DEFAULT_HEIGHTMAP_SPEC, emotion_class=emo,
        intensity=np.asarray(c.intensity).astype(np.float64) / 4.0,
        expression_weights=np.asarray(c.expression_weights, np.float32), corpus=c,
    )
