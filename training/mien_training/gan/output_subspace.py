"""The generator's faces restricted to the training faces' principal subspace (ours, not in the thesis).

Why: the generator's last layer can place a face anywhere in the span of its 512 output directions,
while the corpus' faces lie, to 0.1 mm, in an affine subspace of 178 dimensions (100 ICT identity
modes, 53 expression units, deformation transfer's small remainder). Nothing in training removes
what lies outside it: the critic sees a 64^2 geometry image and the Laplacian term (eq. 5.12) only
penalises roughness. Measured on the ``ict-gan`` of step 7000 (``reports/gan_output_subspace_export.json``,
"before"): each prior sample has 2.34 mm rms outside that subspace, content no training face has,
which costs specificity (thesis §5.4.3) and shows as off-manifold detail (``evaluation.off_manifold``).

Objective: the affine projection onto the training faces' top-K principal subspace,

    P(x) = mu + U U^T (x - mu),

x a face flattened to 3 n_v (mm), mu (3 n_v) the mean training face, U (3 n_v x K) the K leading
principal directions of the centred training faces (orthonormal columns; from the eigenvectors of
their N x N Gram matrix). K is the smallest rank whose projection reconstructs the *validation*
split's faces to an rms vertex error <= ``tolerance_mm`` over the whole mesh (0.1 mm by default,
about the corpus' own distance to the ICT linear span, 0.12 mm): the subspace keeps every face the
data has, and nothing else.

Folded into the generator's last linear layer, so the network, its ONNX graph and the bundle
format stay what they are: with x = r + s (W h + b) (r the reference mesh, s the displacement
scale), P(x) = r + s (W' h + b') where

    W' = U U^T W,    b' = U U^T b + (I - U U^T)(mu - r) / s.

Shapes/units: faces (N, n_v, 3) float mm (a memmap is fine); U (3 n_v, K) float32. Used in training
(``GeneratorConfig.output_subspace_tolerance_mm``); projecting an exported bundle after training is
``mien_training.export.output_subspace_bundle``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from .generator import fold_output_projection

__all__ = ["OutputSubspaceConfig", "OutputSubspace", "fit_output_subspace", "project_faces", "subspace_residual_rms",
           "project_generator"]


@dataclass(frozen=True, kw_only=True)
class OutputSubspaceConfig:
    tolerance_mm: float = 0.1     # rms vertex error of the validation faces' projection (whole mesh)
    max_rank: int = 600           # the rank is searched in 1..max_rank
    chunk: int = 512              # faces per block of the Gram matrix and of the validation pass


@dataclass(frozen=True, kw_only=True)
class OutputSubspace:
    mean: np.ndarray              # (3 n_v,) float64 mm, mean training face
    basis: np.ndarray             # (3 n_v, rank) float32, orthonormal columns
    rank: int
    val_rms_mm: float             # rms vertex error of the projected validation faces (whole mesh)
    train_rms_mm: float           # the same for the training faces
    variance_fraction: float      # share of the training faces' variance inside the subspace
    val_rms_by_rank: dict[int, float]   # a few ranks around and below the chosen one, for the report
    training_faces: int
    validation_faces: int

    @property
    def vertex_count(self) -> int:
        return self.mean.size // 3


def fit_output_subspace(train_faces: np.ndarray, val_faces: np.ndarray, *,
                        config: OutputSubspaceConfig = OutputSubspaceConfig()) -> OutputSubspace:
    """Principal subspace of ``train_faces`` (N, n_v, 3) mm with the rank chosen on ``val_faces`` (M, n_v, 3).

    Raises ``ValueError`` for non-finite faces, mismatched shapes, or when no rank up to ``max_rank``
    reaches the tolerance."""
    if train_faces.ndim != 3 or train_faces.shape[2] != 3 or val_faces.shape[1:] != train_faces.shape[1:]:
        raise ValueError(f"faces must be (N, n_v, 3) with one n_v, got {train_faces.shape} and {val_faces.shape}")
    n, m = len(train_faces), len(val_faces)
    if n < 2 or m < 1:
        raise ValueError("need at least two training faces and one validation face")
    nv = train_faces.shape[1]
    c = config.chunk
    x = np.asarray(train_faces, np.float32).reshape(n, 3 * nv)
    bad = np.nonzero(~np.isfinite(x).all(axis=1))[0]
    if len(bad):
        raise ValueError(f"training face {int(bad[0])}: non-finite coordinates")
    mu = np.zeros(3 * nv)
    for a in range(0, n, c):
        mu += x[a:a + c].astype(np.float64).sum(0)
    mu /= n
    # Gram matrix of the centred training faces, block by block (float64: the trailing ranks matter)
    xc = torch.from_numpy(np.concatenate([(x[a:a + c].astype(np.float64) - mu).astype(np.float32)
                                          for a in range(0, n, c)]))
    del x
    gram = torch.zeros(n, n, dtype=torch.float64)
    for a in range(0, n, c):
        ba = xc[a:a + c].double()
        for b in range(a, n, c):
            blk = ba @ xc[b:b + c].double().T
            gram[a:a + c, b:b + c] = blk
            gram[b:b + c, a:a + c] = blk.T
    ev, evec = torch.linalg.eigh(gram)
    ev, evec = ev.flip(0).clamp_min(0), evec.flip(1)
    kmax = int(min(config.max_rank, n - 1, int((ev > ev[0] * 1e-12).sum())))
    basis = (xc.double().T @ evec[:, :kmax]) / ev[:kmax].sqrt()          # (3 n_v, kmax)
    # residual energy of the validation faces at each rank: |v|^2 - cumsum of squared coefficients
    res = np.zeros(kmax)
    for a in range(0, m, c):
        v = torch.from_numpy(np.asarray(val_faces[a:a + c], np.float64).reshape(-1, 3 * nv) - mu)
        if not torch.isfinite(v).all():
            raise ValueError(f"validation faces {a}..{a + len(v) - 1}: non-finite coordinates")
        coef = v @ basis
        res += float((v ** 2).sum()) - np.cumsum((coef ** 2).sum(0).numpy())
    val_rms = np.sqrt(np.maximum(res, 0.0) / (m * nv))
    ok = np.nonzero(val_rms <= config.tolerance_mm)[0]
    if len(ok) == 0:
        raise ValueError(f"no rank <= {kmax} reconstructs the validation faces to {config.tolerance_mm} mm "
                         f"(rank {kmax}: {val_rms[-1]:.3f} mm)")
    k = int(ok[0]) + 1
    u = basis[:, :k]
    train_res = float(ev[k:].sum())
    shown = sorted({r for r in (25, 50, 100, 150, 200, 300, k - 10, k, k + 10) if 1 <= r <= kmax})
    return OutputSubspace(mean=mu, basis=u.float().numpy(), rank=k, val_rms_mm=float(val_rms[k - 1]),
                          train_rms_mm=float(np.sqrt(train_res / (n * nv))),
                          variance_fraction=float(ev[:k].sum() / ev.sum()),
                          val_rms_by_rank={r: float(val_rms[r - 1]) for r in shown},
                          training_faces=n, validation_faces=m)


def project_faces(faces: np.ndarray | torch.Tensor, subspace: OutputSubspace) -> torch.Tensor:
    """P(x) of faces (B, n_v, 3) mm, float32."""
    x = torch.as_tensor(np.asarray(faces, np.float32)) if not torch.is_tensor(faces) else faces.float()
    mu = torch.from_numpy(subspace.mean.astype(np.float32))
    u = torch.from_numpy(subspace.basis)
    f = x.reshape(len(x), -1) - mu
    return (mu + (f @ u) @ u.T).reshape(x.shape)


def subspace_residual_rms(faces: np.ndarray | torch.Tensor, subspace: OutputSubspace, *,
                          region: int | None = None) -> float:
    """rms vertex distance (mm) of faces (B, n_v, 3) to their projection, over the first ``region`` vertices."""
    x = torch.as_tensor(np.asarray(faces, np.float32)) if not torch.is_tensor(faces) else faces.float()
    d = (x - project_faces(x, subspace))[:, :region]
    return float(d.pow(2).sum(-1).mean().sqrt())


def project_generator(generator: nn.Module, subspace: OutputSubspace) -> nn.Module:
    """A copy of ``generator`` (``gan.generator.Generator``) whose faces are P(G(z)), folded into ``fc2``."""
    g = copy.deepcopy(generator).eval()
    n = int(g.reference.shape[0])
    if subspace.vertex_count != n:
        raise ValueError(f"subspace of {subspace.vertex_count} vertices, generator of {n}")
    w, b = fold_output_projection(weight=g.fc2.weight, bias=g.fc2.bias, reference=g.reference, scale=float(g.scale),
                                  mean=subspace.mean, basis=subspace.basis)
    with torch.no_grad():
        g.fc2.weight.copy_(w)
        g.fc2.bias.copy_(b)
    return g
