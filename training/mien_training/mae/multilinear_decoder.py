"""Multilinear decoder x = mean + U (C x2 w_id x3 w_exp)  (thesis eq. 3.1/3.4).

With ``constant_terms`` the codes are extended by a constant 1 in each mode,
x = mean + U (C x2 [1, w_id] x3 [1, w_exp]), C of shape (r, 1 + d_id, 1 + d_exp): the core then
holds an offset (C[:, 0, 0]), an identity basis (C[:, 1:, 0]), expression units (C[:, 0, 1:]) and
their interactions, so the model contains the additive one and w_exp = 0 is each identity's
neutral (``mae.unit_tensor``).

The core tensor M of eq. 3.1 is stored factored as U (3n x r, the vertex mode compressed
to rank r) times a small core C (r x d_id x d_exp): M_(1) = U C_(1). Both U and C are
learnable parameters; they are initialised from a HOSVD of the complete
identity x expression training tensor (``hosvd_init``, on ``baselines.hosvd``), the mean
face is a fixed buffer.

Shapes: vertices are xyz-interleaved, i.e. x[3*v + c] is coordinate c of vertex v, so
``x.reshape(B, n, 3)`` gives vertex positions (mm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from ..baselines.hosvd import TuckerResult, fit_hosvd


@dataclass(frozen=True)
class HosvdInit:
    """Result of a truncated HOSVD of a complete (n_id, n_exp, n, 3) tensor.

    mean: (3n,) mean face; basis: (3n, r) orthonormal vertex-mode factor U;
    core: (r, d_id, d_exp); id_factor: (n_id, d_id) rows = identity codes of the tensor
    subjects; exp_factor: (n_exp, d_exp) rows = expression codes of the tensor expressions.
    """

    mean: np.ndarray
    basis: np.ndarray
    core: np.ndarray
    id_factor: np.ndarray
    exp_factor: np.ndarray

    @classmethod
    def from_tucker(cls, res: TuckerResult, *, unit_codes: bool = False) -> "HosvdInit":
        """The decoder tensors of a HOSVD / HOOI result (``unit_codes``: see ``hosvd_init``)."""
        a, b, core = res.w_id_train, res.w_exp_train, res.model.core
        if unit_codes:
            si, se = math.sqrt(len(a)), math.sqrt(len(b))
            a, b, core = a * si, b * se, core / (si * se)
        return cls(mean=res.model.mean.reshape(-1), basis=res.model.basis, core=core, id_factor=a, exp_factor=b)

    def reconstruct(self) -> np.ndarray:
        """HOSVD reconstruction of the whole tensor, (n_id, n_exp, 3n)."""
        m = np.einsum("rie,ai,be->abr", self.core, self.id_factor, self.exp_factor, optimize=True)
        return self.mean[None, None, :] + m @ self.basis.T


def hosvd_init(tensor: np.ndarray, *, d_id: int, d_exp: int, rank: int, unit_codes: bool = False) -> HosvdInit:
    """Truncated HOSVD (De Lathauwer 2000; ``baselines.hosvd.fit_hosvd``, vertex basis signs
    ``orient``-ed) of a complete data tensor.

    tensor: (n_id, n_exp, n, 3) or (n_id, n_exp, 3n), in mm. The mean face over all
    entries is subtracted; modes are truncated to d_id (identity), d_exp (expression) and
    ``rank`` (vertex mode, capped at min(n_id n_exp, 3n)). Computed in float64.
    ``unit_codes``: scale the factor rows by sqrt(n_id) / sqrt(n_exp) (and the core by the
    inverse) so that the codes have unit mean square per dimension.
    """
    n_id, n_exp = tensor.shape[:2]
    if d_id > n_id or d_exp > n_exp:
        raise ValueError(f"HOSVD dims ({d_id}, {d_exp}) exceed tensor size ({n_id}, {n_exp})")
    t = np.asarray(tensor).reshape(n_id, n_exp, -1, 3)
    rank = min(rank, n_id * n_exp, 3 * t.shape[2])
    return HosvdInit.from_tucker(fit_hosvd(t, rank_id=d_id, rank_exp=d_exp, rank_vertex=rank, orient=True),
                                 unit_codes=unit_codes)


class MultilinearDecoder(nn.Module):
    """codes (w_id (B, d_id), w_exp (B, d_exp)) -> vertices (B, n, 3) in mm."""

    def __init__(self, *, n_vertices: int, d_id: int, d_exp: int, rank: int, constant_terms: bool = False) -> None:
        super().__init__()
        self.n_vertices = n_vertices
        self.d_id = d_id
        self.d_exp = d_exp
        self.rank = rank
        self.constant_terms = bool(constant_terms)
        c = 1 if constant_terms else 0
        self.register_buffer("mean", torch.zeros(3 * n_vertices))
        self.basis = nn.Parameter(torch.zeros(3 * n_vertices, rank))
        self.core = nn.Parameter(torch.zeros(rank, d_id + c, d_exp + c))

    def augment(self, w: torch.Tensor) -> torch.Tensor:
        """(B, d) -> (B, 1 + d) with a leading 1 when the model has constant terms, else w."""
        if not self.constant_terms:
            return w
        return torch.cat([torch.ones_like(w[:, :1]), w], dim=1)

    @classmethod
    def from_hosvd(cls, init: HosvdInit) -> "MultilinearDecoder":
        n3, r = init.basis.shape
        _, d_id, d_exp = init.core.shape
        dec = cls(n_vertices=n3 // 3, d_id=d_id, d_exp=d_exp, rank=r)
        dec.load_hosvd(init)
        return dec

    @torch.no_grad()
    def load_hosvd(self, init: HosvdInit) -> None:
        self.mean.copy_(torch.as_tensor(init.mean, dtype=torch.float32))
        self.basis.copy_(torch.as_tensor(init.basis, dtype=torch.float32))
        self.core.copy_(torch.as_tensor(init.core, dtype=torch.float32))

    def latent(self, w_id: torch.Tensor, w_exp: torch.Tensor) -> torch.Tensor:
        """C x2 w_id x3 w_exp: (B, r)."""
        w_id, w_exp = self.augment(w_id), self.augment(w_exp)
        di, de = self.core.shape[1], self.core.shape[2]
        t = torch.matmul(w_id, self.core.permute(1, 0, 2).reshape(di, -1))  # (B, r*de)
        t = t.reshape(-1, self.rank, de)
        return torch.bmm(t, w_exp.unsqueeze(-1)).squeeze(-1)

    def forward_flat(self, w_id: torch.Tensor, w_exp: torch.Tensor) -> torch.Tensor:
        """(B, 3n) xyz-interleaved."""
        return self.mean + self.latent(w_id, w_exp) @ self.basis.t()

    def forward(self, w_id: torch.Tensor, w_exp: torch.Tensor) -> torch.Tensor:
        return self.forward_flat(w_id, w_exp).reshape(-1, self.n_vertices, 3)

    def numpy_tensors(self) -> dict[str, np.ndarray]:
        return {
            "mean": self.mean.detach().cpu().numpy().astype(np.float32),
            "basis": self.basis.detach().cpu().numpy().astype(np.float32),
            "core": self.core.detach().cpu().numpy().astype(np.float32),
        }
