"""Normal-direction renders of template-topology meshes for the embedding networks.

Objective: the image representation of thesis App. A.2 ("orthographic projection of the
facial mesh, RGB = normal direction of each vertex"), here with the project's vectorised
rasteriser (``classifier.render.normal_map`` via ``classifier.NormalMapRenderer``).

Shapes/units: input vertices (B, n, 3) float mm in the corpus frame (+y up, +z out of the
face); only the evaluation region (vertices < ``region``) and its triangles are drawn;
output (B, 3, R, R) float32 in [-1, 1] (unit normal xyz; 0 off the mesh). The view window
is fixed from the template's evaluation-region bounding box (so all models and the corpus
are rendered identically). About 6 ms per mesh at R = 96 on one CPU core.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import scipy.sparse as sp

from ..classifier.expression_classifier import NormalMapRenderer
from ..classifier.render import rasterize

__all__ = ["RenderConfig", "make_renderer", "render_batch", "fast_normal_map"]


@dataclass(frozen=True, kw_only=True)
class RenderConfig:
    resolution: int = 96      # thesis: 224 (CPU budget, see the report)
    region: int = 6706        # evaluation region (narrow face)


def make_renderer(*, triangles: np.ndarray, template: np.ndarray, config: RenderConfig) -> NormalMapRenderer:
    return NormalMapRenderer(np.asarray(triangles), config.region, np.asarray(template), resolution=config.resolution)


_SCATTER: dict = {}


def _scatter(tris: np.ndarray, n: int):
    """Sparse (n, m) incidence matrix: vertex normal = sum of its triangles' area normals."""
    key = (id(tris), n)
    if key not in _SCATTER:
        m = len(tris)
        _SCATTER[key] = sp.csr_matrix((np.ones(3 * m), (tris.T.reshape(-1), np.tile(np.arange(m), 3))), shape=(n, m))
    return _SCATTER[key]


def fast_normal_map(renderer: NormalMapRenderer, vertices: np.ndarray) -> np.ndarray:
    """``renderer(vertices)`` (``classifier.render.normal_map`` of the region), with the vertex
    normals accumulated by one sparse product instead of ``np.add.at`` (same values up to
    float rounding, about 10x faster)."""
    v = np.asarray(vertices, np.float64)[: renderer.region]
    t = renderer.tris
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    nrm = _scatter(t, len(v)) @ fn
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    r = renderer.resolution
    _, att = rasterize(v, t, resolution=r, center_mm=renderer.center, extent_mm=renderer.extent, attributes=nrm)
    if att is None:
        return np.zeros((3, r, r), np.float32)
    return np.transpose(att, (2, 0, 1)).astype(np.float32)


def render_batch(renderer: NormalMapRenderer, vertices: np.ndarray) -> np.ndarray:
    """(B, n, 3) mm -> (B, 3, R, R) float32."""
    v = np.asarray(vertices, np.float64)
    return np.stack([fast_normal_map(renderer, x) for x in v]).astype(np.float32) if len(v) else np.zeros(
        (0, 3, renderer.resolution, renderer.resolution), np.float32)
