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

from ..classifier.expression_classifier import NormalMapRenderer

__all__ = ["RenderConfig", "make_renderer", "render_batch"]


@dataclass(frozen=True, kw_only=True)
class RenderConfig:
    resolution: int = 96      # thesis: 224 (CPU budget, see the report)
    region: int = 6706        # evaluation region (narrow face)


def make_renderer(*, triangles: np.ndarray, template: np.ndarray, config: RenderConfig) -> NormalMapRenderer:
    return NormalMapRenderer(np.asarray(triangles), config.region, np.asarray(template), resolution=config.resolution)


def render_batch(renderer: NormalMapRenderer, vertices: np.ndarray) -> np.ndarray:
    """(B, n, 3) mm -> (B, 3, R, R) float32."""
    v = np.asarray(vertices, np.float64)
    return np.stack([renderer(x) for x in v]).astype(np.float32) if len(v) else np.zeros(
        (0, 3, renderer.resolution, renderer.resolution), np.float32)
