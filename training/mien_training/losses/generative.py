"""Generative loss, thesis eq. 3.5: squared vertex L2 between reconstruction and target."""

from __future__ import annotations

import torch


def generative_loss(pred: torch.Tensor, target: torch.Tensor, *, vertex_weight: torch.Tensor | None = None) -> torch.Tensor:
    """Mean over the batch of the per-vertex squared Euclidean error, averaged over vertices.

    pred, target: (B, n, 3) in mm. Eq. 3.5 sums ||x_i - x_hat_i||^2 over all 3n coordinates;
    we divide by n (a constant factor) so that the value reads as a mean squared vertex
    distance in mm^2. vertex_weight (n,) optionally restricts/weights the vertices
    (weights are normalised to sum to n).
    """
    d2 = ((pred.float() - target.float()) ** 2).sum(-1)  # (B, n)
    if vertex_weight is None:
        return d2.mean()
    w = vertex_weight.to(d2) * (vertex_weight.numel() / vertex_weight.sum())
    return (d2 * w).mean()
