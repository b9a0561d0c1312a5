"""Linear neutraliser (ours): the neutral face of a face's identity, predicted linearly from the face,
learned from the real train faces; a face's expression is what the prediction removes.

Why: the nearest-mean judge of ``gan/nearest_mean_judge.py`` first classified a generated expression by
its displacement from the face the *neutral label code* makes, so an offset common to every expression
code (the neutral one included) was invisible to it, and fine-tuning with it let the neutral label
code's faces drift to a 6.9 mm rms expression part (real neutral faces: 0.15 mm; control 3.4 mm;
``reports/gan_nearest_mean_ft.md``). A neutraliser judges a face on its own: E(x) = x − N(x) is about
zero for a real neutral face, so the neutral class of the judge is anchored at "no expression".

Objective: with the train faces' mean m (n_v × 3, mm) and the first ``k`` principal directions U
(3 n_v × k, orthonormal) of the train faces, coefficients a(x) = Uᵀ (x − m); the neutral face n_i of
the face's identity i (one per identity in the corpus) has b = Uᵀ (n_i − m). W (k × k) and the
intercept c (k) minimise

    Σ_j |b_j − a_j W − c|² + ρ |W|²     (ridge ρ relative to the mean of diag(AᵀA)),

over the fitted train faces j (the intercept is needed: n_i − m is offset by minus the mean expression),
and

    N(x) = m + U (a(x) W + c),   E(x) = U (a(x) (I − W) − c)    (both mm; E stays in the span of U).

Fitted on 3000 train faces of the default corpus with k = 150 (``Trainer``; logged by ``gan.train``,
``runs/gan/pair_id_ncm_neu_ft.out``): residual 0.19 mm rms per vertex, E of the real neutral faces 0.11 mm
(their ICT read-out's expression part: 0.15 mm).

Shapes: faces (B, n_v, 3) mm; U stored as (k, 3 n_v). On the ICT-built corpus identity and expression
add linearly, so a linear N can be exact; on scans it is an approximation (fitted residual reported by
``fit``). No ICT model is used: only faces and which identity and which neutral face each belongs to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

__all__ = ["NeutralizerFit", "fit_linear_neutralizer", "LinearNeutralizer"]


@dataclass(frozen=True, kw_only=True)
class NeutralizerFit:
    mean: np.ndarray        # (n_v, 3) mm
    basis: np.ndarray       # (k, 3 n_v) orthonormal rows
    weights: np.ndarray     # (k, k) W
    intercept: np.ndarray   # (k,) c
    residual_mm: float      # rms per vertex of n_i − N(x_j) over the fitted faces (in-span part)
    neutral_rms_mm: float   # rms per vertex of E(n_i) over the identities' neutral faces


def fit_linear_neutralizer(vertices: np.ndarray, *, index: np.ndarray, neutral_of: np.ndarray,
                           components: int = 150, ridge: float = 1e-4, seed: int = 0) -> NeutralizerFit:
    """Fit N on the faces ``index`` ((F,) corpus rows) whose identity's neutral face is the corpus row
    ``neutral_of`` ((F,), same order). ``components`` ≤ F."""
    index = np.asarray(index, np.int64)
    neutral_of = np.asarray(neutral_of, np.int64)
    if index.shape != neutral_of.shape or index.size < components:
        raise ValueError(f"need as many neutral rows as faces and at least {components} faces, got "
                         f"{index.size} faces, {neutral_of.size} neutral rows")
    order = np.argsort(index)
    x = np.asarray(vertices[index[order]], np.float32).reshape(index.size, -1)
    x = x[np.argsort(order)]
    mean = x.mean(0, dtype=np.float64).astype(np.float32)
    xc = torch.from_numpy(x - mean)
    with torch.random.fork_rng():            # svd_lowrank draws from the global generator: leave it as it was
        torch.manual_seed(seed)
        _, _, v = torch.svd_lowrank(xc, q=components + 10, niter=3)
    basis = v[:, :components].T.contiguous()                      # (k, 3 n_v)
    a = xc @ basis.T                                              # (F, k)
    uniq, inv = np.unique(neutral_of, return_inverse=True)
    nrm = np.asarray(vertices[uniq], np.float32).reshape(uniq.size, -1) - mean
    b_u = torch.from_numpy(nrm) @ basis.T
    b = b_u[torch.from_numpy(inv)]
    a1 = torch.cat([a.double(), torch.ones(a.shape[0], 1, dtype=torch.float64)], 1)   # intercept column
    ata = a1.T @ a1
    reg = torch.eye(components + 1, dtype=torch.float64) * ridge * float(torch.diagonal(ata)[:-1].mean())
    reg[-1, -1] = 0.0                                             # the intercept is not shrunk
    sol = torch.linalg.solve(ata + reg, a1.T @ b.double()).float()
    w, c = sol[:-1], sol[-1]
    n_v = x.shape[1] // 3
    res = ((b - a @ w - c) ** 2).sum(1).mean() / n_v
    e_neutral = b_u - b_u @ w - c                                 # E of each neutral face (its a is its b)
    return NeutralizerFit(mean=mean.reshape(n_v, 3), basis=basis.numpy(), weights=w.numpy(), intercept=c.numpy(),
                          residual_mm=float(res.sqrt()),
                          neutral_rms_mm=float(((e_neutral ** 2).sum(1).mean() / n_v).sqrt()))


class LinearNeutralizer(nn.Module):
    """E(x) = U (a(x) (I − W) − c) of a :class:`NeutralizerFit` (no trainable parameters)."""

    def __init__(self, fit: NeutralizerFit) -> None:
        super().__init__()
        k = fit.weights.shape[0]
        self.register_buffer("mean", torch.from_numpy(np.asarray(fit.mean, np.float32).reshape(-1)), persistent=False)
        self.register_buffer("basis", torch.from_numpy(np.asarray(fit.basis, np.float32)), persistent=False)
        self.register_buffer("keep", torch.eye(k) - torch.from_numpy(np.asarray(fit.weights, np.float32)),
                             persistent=False)
        self.register_buffer("intercept", torch.from_numpy(np.asarray(fit.intercept, np.float32)), persistent=False)

    def forward(self, x: Tensor) -> Tensor:
        """(B, n_v, 3) mm -> (B, n_v, 3) the expression E(x), mm."""
        a = (x.float().reshape(x.shape[0], -1) - self.mean[None]) @ self.basis.T
        return ((a @ self.keep - self.intercept[None]) @ self.basis).reshape(x.shape[0], -1, 3)
