"""Corpus access shared by the evaluation metrics.

Loads the cached synthetic corpus (``mien_training.corpus``; 8530 samples, 9409 vertices, mm,
evaluation region = first 6706 vertices) exactly as ``mae.evaluate`` does, and exposes the
fields the metrics need as plain arrays. ``key`` identifies the corpus (its cache folder name,
e.g. ``corpus-6540368db0e23309``) and keys every cached evaluation artefact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EvalCorpus", "load_eval_corpus"]


@dataclass(frozen=True, kw_only=True)
class EvalCorpus:
    key: str
    vertices: np.ndarray            # (N, n, 3) float32 mm (memmap)
    triangles: np.ndarray           # (m, 3)
    template: np.ndarray            # (n, 3) mm
    landmarks: np.ndarray           # (68,)
    region: int                     # 6706
    identity: np.ndarray            # (N,) identity id
    split: np.ndarray               # (N,) 'train' | 'val' | 'test'
    label: np.ndarray               # (N,) expression label (92 names) or -1
    label_names: tuple[str, ...]
    kind: np.ndarray                # (N,) 'tensor' | 'arkit' | 'viseme' | 'mixture'
    emotion: np.ndarray             # (N,) -1 or 0..6
    intensity: np.ndarray           # (N,) 0..4
    identity_weights: np.ndarray    # (N, 100) ICT ground truth
    expression_weights: np.ndarray  # (N, 53) ICT ground truth
    tensor_shape: tuple[int, int]   # (identities, expressions) of the complete train tensor (first rows)


def load_eval_corpus() -> EvalCorpus:
    from ..config import CorpusConfig
    from ..corpus import build_corpus

    c = build_corpus(config=CorpusConfig())
    key = c.cache_path.name if c.cache_path is not None else "in-memory"
    return EvalCorpus(key=key, vertices=c.vertices, triangles=np.asarray(c.template.triangles),
                      template=np.asarray(c.template.positions, np.float64), landmarks=np.asarray(c.template.landmarks),
                      region=int(c.eval_vertex_count), identity=np.asarray(c.identity_id), split=np.asarray(c.split).astype(str),
                      label=np.asarray(c.expression_label), label_names=tuple(c.expression_names),
                      kind=np.asarray(c.kind).astype(str), emotion=np.asarray(c.emotion), intensity=np.asarray(c.intensity),
                      identity_weights=np.asarray(c.identity_weights, np.float64),
                      expression_weights=np.asarray(c.expression_weights, np.float64),
                      tensor_shape=(len(c.tensor_identity_ids), int(c.tensor_expression_count)))
