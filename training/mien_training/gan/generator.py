"""MLP generator of the chapter-5 GAN (thesis §5.3.2, Appendix A.1 (a)).

``G(z_id, z_exp, z_vis, z_noise)``: the four codes (each (B, d) float32, priors N(0, I)) are
concatenated in :data:`FACTORS` order into z (B, 100), then

    h = LeakyReLU_0.2(Linear(z, 512));  d = Linear(h, 3 n_v) * displacement_scale_mm

and the output is ``reference + d.reshape(B, n_v, 3)``: vertex positions in mm, template vertex
order, corpus frame (+y up, +z out). The reference mesh (mean training face) is a buffer of the
module, so the network is self-contained (ONNX export, ``checkpoint.load_generator``).
``displacements`` returns ``d`` alone (used by the Laplacian regulariser, eq. 5.12).

Output subspace (ours, not in the thesis; ``GeneratorConfig.output_subspace_tolerance_mm``): with
:meth:`Generator.set_output_subspace` the faces are projected, inside the network and during training,
onto the affine subspace ``mu + span(U)`` of the training faces (``gan/output_subspace.py``):
``x' = mu + U U^T (x - mu)``, ``mu`` (3 n_v) and ``U`` (3 n_v, K) buffers. The critic, the class heads
and the Laplacian term then only ever see (and shape) faces in that subspace. :func:`fold_output_projection`
folds the projection into ``fc2`` (the bundle's graph is the plain MLP); :meth:`Generator.folded` returns
that plain generator.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import Tensor, nn

from .config import FACTORS, GeneratorConfig

__all__ = ["Generator", "fold_output_projection"]


class Generator(nn.Module):
    """Two fully connected layers -> displacements from a reference mesh (mm)."""

    def __init__(self, *, reference: np.ndarray | Tensor, config: GeneratorConfig = GeneratorConfig()) -> None:
        super().__init__()
        ref = torch.as_tensor(np.asarray(reference, dtype=np.float32))
        if ref.ndim != 2 or ref.shape[1] != 3:
            raise ValueError(f"reference must be (n_v, 3), got {tuple(ref.shape)}")
        dims = config.dims
        if tuple(dims) != FACTORS:
            raise ValueError(f"factor order must be {FACTORS}, got {tuple(dims)}")
        self.config = config
        self.factor_dims: dict[str, int] = dict(dims)
        self.n_vertices = int(ref.shape[0])
        self.register_buffer("reference", ref.clone())
        self.fc1 = nn.Linear(config.latent_dim, config.hidden)
        self.act = nn.LeakyReLU(config.leaky_slope)
        self.fc2 = nn.Linear(config.hidden, 3 * self.n_vertices)
        self.scale = float(config.displacement_scale_mm)
        # start near the reference face: small last layer (ours)
        with torch.no_grad():
            self.fc2.weight.mul_(0.1)
            self.fc2.bias.zero_()

    # ---- output subspace (ours) -------------------------------------------------------------
    @property
    def has_output_subspace(self) -> bool:
        return getattr(self, "output_basis", None) is not None

    def set_output_subspace(self, *, mean: np.ndarray | Tensor, basis: np.ndarray | Tensor) -> None:
        """Project every face onto ``mean + span(basis)``: ``mean`` (3 n_v,) mm, ``basis`` (3 n_v, K) with
        orthonormal columns (``gan.output_subspace.OutputSubspace``). Stored as buffers (saved with the state) on
        the device of the generator's reference mesh, wherever ``mean`` and ``basis`` are."""
        mu = _cpu_float32(mean).reshape(-1)
        u = _cpu_float32(basis)
        n3 = 3 * self.n_vertices
        if mu.shape != (n3,) or u.ndim != 2 or u.shape[0] != n3 or not 0 < u.shape[1] <= n3:
            raise ValueError(f"output subspace must be mean ({n3},) and basis ({n3}, K), got {tuple(mu.shape)} "
                             f"and {tuple(u.shape)}")
        if not (torch.isfinite(mu).all() and torch.isfinite(u).all()):
            raise ValueError("output subspace has non-finite entries")
        gram = u.double().T @ u.double()
        if float((gram - torch.eye(u.shape[1], dtype=torch.float64)).abs().max()) > 1e-3:
            raise ValueError("output subspace basis columns are not orthonormal")
        self.register_buffer("output_mean", mu.clone().to(self.reference.device))
        self.register_buffer("output_basis", u.clone().to(self.reference.device))

    def folded(self) -> "Generator":
        """A plain generator (no subspace buffers) with the same faces: the projection folded into ``fc2``."""
        g = copy.deepcopy(self)        # (a new Generator would draw its initial weights from the global RNG)
        if self.has_output_subspace:
            w, b = fold_output_projection(weight=self.fc2.weight, bias=self.fc2.bias, reference=self.reference,
                                          scale=self.scale, mean=self.output_mean, basis=self.output_basis)
            del g.output_mean, g.output_basis
            with torch.no_grad():
                g.fc2.weight.copy_(w)
                g.fc2.bias.copy_(b)
        return g

    def latent(self, identity: Tensor, expression: Tensor, viseme: Tensor, noise: Tensor) -> Tensor:
        """Concatenate the factor codes into z (B, latent_dim), checking their widths."""
        parts = (identity, expression, viseme, noise)
        tracing = torch.jit.is_tracing() or torch.compiler.is_compiling()
        for name, p in zip(FACTORS, parts if not tracing else ()):
            if p.ndim != 2 or p.shape[1] != self.factor_dims[name]:
                raise ValueError(f"{name} code must be (B, {self.factor_dims[name]}), got {tuple(p.shape)}")
        return torch.cat(parts, dim=1)

    def displacements(self, identity: Tensor, expression: Tensor, viseme: Tensor, noise: Tensor) -> Tensor:
        """(B, n_v, 3) displacement from the reference, mm."""
        z = self.latent(identity, expression, viseme, noise)
        d = self.fc2(self.act(self.fc1(z))) * self.scale
        if self.has_output_subspace:   # x = r + d -> mu + U U^T (x - mu); d' = x' - r
            f = d + (self.reference.reshape(1, -1) - self.output_mean)
            d = (self.output_mean - self.reference.reshape(1, -1)) + (f @ self.output_basis) @ self.output_basis.T
        return d.reshape(z.shape[0], self.n_vertices, 3)

    def forward(self, identity: Tensor, expression: Tensor, viseme: Tensor, noise: Tensor) -> Tensor:
        """(B, n_v, 3) float32 vertex positions, mm (reference + displacement), template order."""
        return self.reference + self.displacements(identity, expression, viseme, noise)

    def sample_codes(self, *, batch: int, generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """Codes of all factors drawn from their N(0, I) priors."""
        return {k: torch.randn(batch, d, generator=generator) for k, d in self.factor_dims.items()}


def _cpu_float32(x: np.ndarray | Tensor) -> Tensor:
    """A float32 CPU tensor of an array or a tensor on any device."""
    if isinstance(x, Tensor):
        return x.detach().to(device="cpu", dtype=torch.float32)
    return torch.as_tensor(np.asarray(x, dtype=np.float32))


def fold_output_projection(*, weight: Tensor, bias: Tensor, reference: Tensor, scale: float, mean: np.ndarray | Tensor,
                           basis: np.ndarray | Tensor) -> tuple[Tensor, Tensor]:
    """(W', b') of the last linear layer such that ``r + s (W' h + b') = P(r + s (W h + b))`` for every h, with
    P(x) = mu + U U^T (x - mu): ``W' = U U^T W``, ``b' = U U^T b + (I - U U^T)(mu - r) / s``. ``weight``
    (3 n_v, H), ``bias`` and ``reference`` 3 n_v entries (mm), ``basis`` (3 n_v, K) orthonormal columns; computed
    in float64, returned float32."""
    u = torch.as_tensor(basis).double()
    mu = torch.as_tensor(mean).double().reshape(-1)
    r = torch.as_tensor(reference).detach().double().reshape(-1)
    w, b = weight.detach().double(), bias.detach().double()
    off = mu - r
    w_new = u @ (u.T @ w)
    b_new = u @ (u.T @ b) + (off - u @ (u.T @ off)) / float(scale)
    return w_new.float(), b_new.float()
