"""Losses of the chapter-5 GAN (thesis eqs. 5.2, 5.6-5.12).

* WGAN-GP (eq. 5.2 + Gulrajani et al. 2017): critic loss E[D(fake)] - E[D(real)] + gp * E[(|grad D(x_hat)| - 1)^2]
  with x_hat uniform on segments between the (normalised, noisy) real and fake geometry images;
  generator loss -E[D(fake)].
* Classification (eqs. 5.7, 5.9): cross entropy, minus the log-likelihood; on real data weighted
  per class (King & Zeng 2001 weights, ``labels.king_zeng_weights``), unlabelled samples (-1)
  ignored; the result is the weighted mean over the labelled samples (0 if there are none).
* Feature loss (eqs. 5.10-5.11): features (2P, F) ordered in pairs (2k, 2k+1) that share one code;
  2/N sum_pairs (1 - cos) = mean over pairs of (1 - cos).
* Laplacian regulariser (eq. 5.12): ||L d||^2 with L the cotangent Laplace-Beltrami operator of
  the reference mesh (Meyer et al. 2003: L = M^-1 (D - W), W_ij = (cot a + cot b)/2, M = lumped
  barycentric vertex areas in mm^2) applied to the displacements d expressed in units of
  ``unit_mm`` (config ``laplacian_unit_mm``); the mean over the batch of the squared norm of the
  (x, y, z) Laplacian vector, averaged over the vertices either weighted by their areas M_i / sum M
  (``weighting="area"``: the discrete L2 norm of the Laplacian over the surface, the default) or
  uniformly (``weighting="vertex"``: the runs before 2026-12-13), see :class:`LaplacianRegularizer`.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .random_draws import rand_on
from .uv_parameterization import cotangent_weights

__all__ = ["critic_wasserstein", "generator_adversarial", "gradient_penalty", "weighted_cross_entropy",
           "feature_loss", "cotangent_laplacian", "LaplacianRegularizer"]


def critic_wasserstein(real: Tensor, fake: Tensor) -> Tensor:
    """E[D(fake)] - E[D(real)] (the critic minimises it; -L_GAN of eq. 5.2)."""
    return fake.mean() - real.mean()


def generator_adversarial(fake: Tensor) -> Tensor:
    """-E[D(G(z))] (the generator minimises it)."""
    return -fake.mean()


def gradient_penalty(critic, real: Tensor, fake: Tensor, *, generator: torch.Generator | None = None) -> Tensor:
    """E[(||grad_x critic(x_hat)||_2 - 1)^2], x_hat = a real + (1 - a) fake, a ~ U(0, 1) per sample.

    ``critic``: callable image (B, C, H, W) -> score (B, 1).
    """
    a = rand_on((real.shape[0], 1, 1, 1), generator=generator, dtype=real.dtype, device=real.device)
    x = (a * real.detach() + (1 - a) * fake.detach()).requires_grad_(True)
    score = critic(x)
    (g,) = torch.autograd.grad(score.sum(), x, create_graph=True)
    return ((g.flatten(1).norm(dim=1) - 1.0) ** 2).mean()


def weighted_cross_entropy(logits: Tensor, labels: Tensor, *, class_weights: Tensor | None = None) -> Tensor:
    """Weighted mean cross entropy over the samples with label >= 0 (0 if none)."""
    m = labels >= 0
    if not bool(m.any()):
        return logits.sum() * 0.0
    lg, lb = logits[m].float(), labels[m]
    ce = F.cross_entropy(lg, lb, reduction="none")
    if class_weights is None:
        return ce.mean()
    w = class_weights[lb]
    return (w * ce).sum() / w.sum().clamp_min(1e-12)


def feature_loss(features: Tensor) -> Tensor:
    """Mean over pairs (rows 2k, 2k+1) of 1 - cos(f_2k, f_2k+1) (eqs. 5.10-5.11)."""
    f = features.float()
    return (1.0 - F.cosine_similarity(f[0::2], f[1::2], dim=1, eps=1e-8)).mean()


def cotangent_laplacian(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """COO (rows, cols, values) of L = M^-1 (D - W) and the lumped areas M (mm^2).

    Rows sum to 0, so L maps constant fields to 0. Units: 1/mm^2 (for positions in mm).
    """
    p = np.asarray(positions, np.float64)
    t = np.asarray(triangles, np.int64)
    n = p.shape[0]
    w = cotangent_weights(p, t).tocoo()
    area = 0.5 * np.linalg.norm(np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]), axis=1)
    mass = np.zeros(n)
    for k in range(3):
        np.add.at(mass, t[:, k], area / 3.0)
    deg = np.zeros(n)
    np.add.at(deg, w.row, w.data)
    rows = np.concatenate([np.arange(n), w.row])
    cols = np.concatenate([np.arange(n), w.col])
    vals = np.concatenate([deg, -w.data]) / mass[rows]
    return rows, cols, vals, mass


class LaplacianRegularizer(nn.Module):
    """L_reg = mean over the batch of sum_i a_i ||(L d)_i||^2 (eq. 5.12), d (B, n_v, 3) in mm.

    ``unit_mm``: d is expressed in this unit before applying L (config ``laplacian_unit_mm``).
    The thesis writes ||L v||^2 without saying how the vertices are summed. ``weighting``:

    * ``"area"``: a_i = M_i / sum M, the discrete version of the integral of |Delta d|^2 over the
      surface divided by its area, independent of how finely each region is meshed;
    * ``"vertex"``: a_i = 1 / n_v. On the ICT template this is dominated by the smallest-area
      vertices (L = M^-1 (D - W) grows like 1 / M_i): the 1% of vertices with the largest term
      carry 97% of the real training faces' energy, and a generator can add vertex-level noise
      everywhere else at almost no cost (measured in ``reports/gan_laplacian.md``).
    """

    def __init__(self, *, positions: np.ndarray, triangles: np.ndarray, unit_mm: float = 1.0,
                 weighting: str = "area") -> None:
        super().__init__()
        if weighting not in ("area", "vertex"):
            raise ValueError(f"weighting must be 'area' or 'vertex', got {weighting!r}")
        r, c, v, mass = cotangent_laplacian(positions, triangles)
        n = np.asarray(positions).shape[0]
        self.n = n
        self.unit = float(unit_mm)
        self.weighting = weighting
        a = mass / mass.sum() if weighting == "area" else np.full(n, 1.0 / n)
        self.register_buffer("lap", torch.sparse_coo_tensor(np.stack([r, c]), v.astype(np.float32), (n, n),
                                                          check_invariants=True).coalesce())
        self.register_buffer("vertex_weight", torch.as_tensor(a, dtype=torch.float32))

    def apply(self, d: Tensor) -> Tensor:
        """(B, n, 3) -> (B, n, 3) Laplacian of each coordinate."""
        b = d.shape[0]
        x = d.float().permute(1, 0, 2).reshape(self.n, b * 3) / self.unit
        y = torch.sparse.mm(self.lap, x)
        return y.reshape(self.n, b, 3).permute(1, 0, 2)

    def per_vertex(self, d: Tensor) -> Tensor:
        """(B, n, 3) -> (n,) batch mean of ||(L d)_i||^2 (unweighted)."""
        return (self.apply(d) ** 2).sum(-1).mean(0)

    def forward(self, d: Tensor) -> Tensor:
        return (self.per_vertex(d) * self.vertex_weight).sum()
