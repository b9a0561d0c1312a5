"""One interface over the generative face models compared in thesis §5.4.4-5.4.5.

Objective: every metric of ``mien_training.evaluation`` sees a model only through
:class:`FaceModel`: its factors and their dimensions, a prior to sample codes from, a
differentiable decoder, and the mapping between *raw* codes (what the decoder takes) and
*normalized* codes u = (z - prior mean) / prior std. Regularisers (eq. 5.13) penalise
``|u|^2``, so a weight lambda means the same for every model ("one prior-std unit").

Shapes/units: codes are ``dict[str, Tensor]`` with one (B, dim) float32 entry per factor;
``decode`` returns (B, n, 3) float32 mm in the corpus frame (n = 9409 template vertices, or
``len(vertices)`` when a vertex subset is asked for).

Adapters:

* :class:`GanFaceModel`: a run of ``mien_training.gan`` (``checkpoint.load_generator``);
  factors identity 65, expression 20, viseme 10, noise 5, priors N(0, I). For decoupling,
  "expression" means the expression *and* viseme codes together (``expression_factors``),
  the noise is a nuisance factor resampled with the other side.
* :class:`MultilinearFaceModel`: the MAE bundle (``assets/models/ict-mae``) evaluated from
  its native tensors, x = mean + U (C x2 w_id x3 w_exp) (docs/bundle-format.md), in torch
  (differentiable); priors = the manifest's per-factor mean / std.
* :class:`LinearFaceModel`: the additive linear model (``baselines.linear.LinearModel``,
  Amberg et al. 2008), x = mean + U_id w_id + U_exp w_exp, fitted on the corpus' training
  samples by :func:`fit_linear_from_corpus`; priors = mean / std of the training scores.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import torch

__all__ = ["decode_numpy", "sample_with_shared", "FaceModel", "PriorFaceModel", "GanFaceModel", "MultilinearFaceModel", "LinearFaceModel",
           "load_mae_bundle", "fit_linear_from_corpus", "REPO_ROOT"]

REPO_ROOT = Path(__file__).resolve().parents[3]


@runtime_checkable
class FaceModel(Protocol):
    name: str
    factor_dims: dict[str, int]
    identity_factors: tuple[str, ...]      # held fixed for "same identity"
    expression_factors: tuple[str, ...]    # held fixed for "same expression"

    def sample_codes(self, n: int, *, generator: torch.Generator) -> dict[str, torch.Tensor]: ...

    def decode(self, codes: dict[str, torch.Tensor], *, vertices: torch.Tensor | slice | None = None) -> torch.Tensor:
        """(B, n, 3) mm, or only the rows ``vertices`` (index tensor or slice)."""
        ...

    def to_raw(self, normalized: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]: ...

    def to_normalized(self, raw: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]: ...


class PriorFaceModel:
    """Shared prior logic: independent normal prior (mean, std) per factor dimension."""

    name: str = "model"
    identity_factors: tuple[str, ...] = ("identity",)
    expression_factors: tuple[str, ...] = ("expression",)

    def __init__(self, *, name: str, prior_mean: dict[str, np.ndarray], prior_std: dict[str, np.ndarray]) -> None:
        self.name = name
        self.prior_mean = {k: torch.as_tensor(np.asarray(v), dtype=torch.float32) for k, v in prior_mean.items()}
        self.prior_std = {k: torch.as_tensor(np.asarray(v), dtype=torch.float32) for k, v in prior_std.items()}
        self.factor_dims = {k: int(v.shape[0]) for k, v in self.prior_mean.items()}

    @property
    def nuisance_factors(self) -> tuple[str, ...]:
        return tuple(k for k in self.factor_dims if k not in self.identity_factors + self.expression_factors)

    def sample_codes(self, n: int, *, generator: torch.Generator) -> dict[str, torch.Tensor]:
        """Raw codes drawn from the prior: (n, dim) per factor."""
        u = {k: torch.randn(n, d, generator=generator) for k, d in self.factor_dims.items()}
        return self.to_raw(u)

    def to_raw(self, normalized: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: self.prior_mean[k] + self.prior_std[k] * v for k, v in normalized.items()}

    def to_normalized(self, raw: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: (v - self.prior_mean[k]) / self.prior_std[k] for k, v in raw.items()}

    def decode(self, codes: dict[str, torch.Tensor], *, vertices: torch.Tensor | None = None) -> torch.Tensor:
        raise NotImplementedError


class MultilinearFaceModel(PriorFaceModel):
    """x = mean + U (C x2 w_id x3 w_exp); mean (3n,), basis U (3n, r), core C (r, d_id, d_exp), or with
    ``constant_terms`` C (r, 1 + d_id, 1 + d_exp) over [1, w] in each mode."""

    def __init__(self, *, name: str, mean: np.ndarray, basis: np.ndarray, core: np.ndarray,
                 prior_mean: dict[str, np.ndarray], prior_std: dict[str, np.ndarray],
                 constant_terms: bool = False) -> None:
        super().__init__(name=name, prior_mean=prior_mean, prior_std=prior_std)
        self.mean = torch.from_numpy(np.array(mean, np.float32)).reshape(-1, 3)       # (n, 3)
        r = basis.shape[1]
        self.basis = torch.from_numpy(np.array(basis, np.float32)).reshape(-1, 3, r)  # (n, 3, r)
        self.core = torch.from_numpy(np.array(core, np.float32))
        self.constant_terms = bool(constant_terms)

    def decode(self, codes, *, vertices=None):
        wi, we = codes["identity"].float(), codes["expression"].float()
        if self.constant_terms:
            wi = torch.cat([torch.ones_like(wi[:, :1]), wi], 1)
            we = torch.cat([torch.ones_like(we[:, :1]), we], 1)
        y = torch.einsum("rij,bi,bj->br", self.core, wi, we)                           # (B, r)
        m, u = (self.mean, self.basis) if vertices is None else (self.mean[vertices], self.basis[vertices])
        return m[None] + torch.einsum("vcr,br->bvc", u, y)


def load_mae_bundle(bundle: Path = REPO_ROOT / "assets" / "models" / "ict-mae", *, name: str = "MAE") -> MultilinearFaceModel:
    """The MAE from a mien bundle's native tensors (``bundles.native``)."""
    from ..bundles.native import read_native

    man = json.loads((bundle / "manifest.json").read_text())
    nat = man.get("native") or {}
    if nat.get("kind") != "multilinear":
        raise ValueError(f"{bundle}: native kind {nat.get('kind')!r} is not multilinear")
    t = read_native(bundle)
    pm = {f["name"]: np.asarray(f["prior"]["mean"], np.float64) for f in man["factors"]}
    ps = {f["name"]: np.asarray(f["prior"]["std"], np.float64) for f in man["factors"]}
    return MultilinearFaceModel(name=name, mean=t.mean, basis=t.basis, core=t.core, prior_mean=pm, prior_std=ps,
                                constant_terms=t.constant_terms)


class LinearFaceModel(PriorFaceModel):
    """Additive model x = mean + U_id w_id + U_exp w_exp (orthonormal bases, mm)."""

    def __init__(self, *, name: str, mean: np.ndarray, id_basis: np.ndarray, exp_basis: np.ndarray,
                 prior_mean: dict[str, np.ndarray], prior_std: dict[str, np.ndarray]) -> None:
        super().__init__(name=name, prior_mean=prior_mean, prior_std=prior_std)
        self.mean = torch.from_numpy(np.array(mean, np.float32)).reshape(-1, 3)
        self.id_basis = torch.as_tensor(np.asarray(id_basis, np.float32)).reshape(self.mean.shape[0], 3, -1)
        self.exp_basis = torch.as_tensor(np.asarray(exp_basis, np.float32)).reshape(self.mean.shape[0], 3, -1)

    def decode(self, codes, *, vertices=None):
        m, a, b = ((self.mean, self.id_basis, self.exp_basis) if vertices is None
                   else (self.mean[vertices], self.id_basis[vertices], self.exp_basis[vertices]))
        return (m[None] + torch.einsum("vcd,bd->bvc", a, codes["identity"].float())
                + torch.einsum("vcd,bd->bvc", b, codes["expression"].float()))


def fit_linear_from_corpus(corpus, *, rank_id: int = 65, rank_exp: int = 20, seed: int = 0,
                           name: str = "Linear (additive)") -> LinearFaceModel:
    """Amberg et al. 2008 / thesis "3DMM" on the corpus' training samples, as in
    ``mae.evaluate.linear_model``: identity PCA of the training identities' neutral faces
    (200), expression PCA (uncentred, so w_exp = 0 is the neutral) of every training
    sample's offset from its identity's neutral (labelled and unlabelled, 7000), leading
    directions by randomized SVD (``torch.svd_lowrank``, q = rank + 20, 6 power iterations).
    Codes are the PCA scores; priors their sample mean / std."""
    from ..baselines.fitting import Prior
    from ..baselines.hosvd import leading_left_singular_vectors

    tr = np.nonzero(corpus.split == "train")[0]
    neut = tr[corpus.label[tr] == 0]
    ids = corpus.identity[tr]
    neutral_of = {}
    for k in neut:
        neutral_of.setdefault(int(corpus.identity[k]), int(k))
    keep = tr[np.array([int(i) in neutral_of for i in ids])]
    order = sorted(neutral_of)
    nm = np.asarray(corpus.vertices[[neutral_of[i] for i in order]], np.float64).reshape(len(order), -1)
    mean = nm.mean(0)
    u_id, _ = leading_left_singular_vectors((nm - mean).T, rank_id)
    w_id = (nm - mean) @ u_id
    slot = {i: s for s, i in enumerate(order)}
    off = np.empty((len(keep), nm.shape[1]), np.float32)
    for s in range(0, len(keep), 512):
        kk = keep[s:s + 512]
        off[s:s + len(kk)] = (np.asarray(corpus.vertices[kk], np.float32).reshape(len(kk), -1)
                              - nm[[slot[int(corpus.identity[k])] for k in kk]].astype(np.float32))
    torch.manual_seed(seed)
    x = torch.from_numpy(off)
    _, _, v = torch.svd_lowrank(x, q=rank_exp + 20, niter=6)
    u_exp = v[:, :rank_exp].double().numpy()
    w_exp = off.astype(np.float64) @ u_exp
    pid, pexp = Prior.from_codes(w_id), Prior.from_codes(w_exp)
    return LinearFaceModel(name=name, mean=mean, id_basis=u_id, exp_basis=u_exp,
                           prior_mean={"identity": pid.mean, "expression": pexp.mean},
                           prior_std={"identity": pid.std, "expression": pexp.std})


class GanFaceModel(PriorFaceModel):
    """A trained ``mien_training.gan`` generator. Priors N(0, I) per factor (the GAN's)."""

    expression_factors = ("expression", "viseme")

    def __init__(self, *, name: str, generator: torch.nn.Module, meta=None, factor_dims: dict[str, int] | None = None) -> None:
        dims = dict(factor_dims if factor_dims is not None else getattr(generator, "factor_dims"))
        super().__init__(name=name, prior_mean={k: np.zeros(d) for k, d in dims.items()},
                         prior_std={k: np.ones(d) for k, d in dims.items()})
        if getattr(generator, "has_output_subspace", False):
            generator = generator.folded()   # same faces; decode(vertices=...) below reads fc2's rows
        self.generator = generator.eval()
        for p in self.generator.parameters():
            p.requires_grad_(False)
        self.meta = meta
        if "viseme" not in dims:
            self.expression_factors = ("expression",)

    @classmethod
    def from_run(cls, run_dir: Path, *, name: str | None = None) -> "GanFaceModel":
        from ..gan.checkpoint import load_generator

        gen, meta = load_generator(run_dir)
        return cls(name=name or f"GAN ({Path(run_dir).name})", generator=gen, meta=meta)

    def decode(self, codes, *, vertices=None):
        args = {k: codes[k].float() for k in self.factor_dims}
        g = self.generator
        if vertices is not None and all(hasattr(g, a) for a in ("latent", "fc1", "fc2", "act", "reference", "scale")):
            # only the requested rows of the last layer (the landmark fit decodes 68 of 9409 vertices)
            h = g.act(g.fc1(g.latent(**args)))
            if isinstance(vertices, slice):
                a, b, _ = vertices.indices(g.reference.shape[0])
                w, bias, ref = g.fc2.weight[3 * a:3 * b], g.fc2.bias[3 * a:3 * b], g.reference[a:b]
            else:
                rows = (3 * vertices[:, None] + torch.arange(3)[None]).reshape(-1)
                w, bias, ref = g.fc2.weight[rows], g.fc2.bias[rows], g.reference[vertices]
            d = torch.nn.functional.linear(h, w, bias) * g.scale
            return ref[None] + d.reshape(len(h), ref.shape[0], 3)
        out = g(**args)
        return out if vertices is None else out[:, vertices]


class OnnxGanFaceModel(PriorFaceModel):
    """A GAN as shipped: the bundle's ``decoder.onnx`` run by ONNX Runtime (CPU), priors from its
    manifest. For a shipped model whose training run is not at hand (what the app evaluates)."""

    expression_factors = ("expression", "viseme")

    def __init__(self, *, name: str, session, factors: list[dict], presets: list[dict] | None = None) -> None:
        super().__init__(name=name, prior_mean={f["name"]: np.asarray(f["prior"]["mean"], np.float64) for f in factors},
                         prior_std={f["name"]: np.asarray(f["prior"]["std"], np.float64) for f in factors})
        self.session = session
        self.presets = list(presets or [])      # the manifest's named codes ({"name", "factor", "code", ...})
        self.inputs = [i.name for i in session.get_inputs()]
        missing = set(self.inputs) - set(self.factor_dims)
        if missing:
            raise ValueError(f"decoder inputs {sorted(missing)} are not factors of the manifest")
        if "viseme" not in self.factor_dims:
            self.expression_factors = ("expression",)

    def decode(self, codes, *, vertices=None):
        out = self.session.run(None, {k: codes[k].detach().float().numpy() for k in self.inputs})[0]
        x = torch.from_numpy(np.asarray(out, np.float32))
        return x if vertices is None else x[:, vertices]


def load_gan_bundle(bundle: Path = REPO_ROOT / "assets" / "models" / "ict-gan", *, name: str = "GAN (bundle)",
                    threads: int = 1) -> OnnxGanFaceModel:
    """The GAN of a mien bundle (``kind: gan``): its decoder graph through ONNX Runtime."""
    from ..bundles.gan import read_gan_manifest
    from ..bundles.ort import ort_session

    man, decoder = read_gan_manifest(bundle)
    session = ort_session(decoder, threads=threads)
    return OnnxGanFaceModel(name=name, session=session, factors=man["factors"], presets=man.get("presets", []))


@torch.no_grad()
def decode_numpy(model: FaceModel, codes: dict[str, torch.Tensor], *, vertex_count: int | None = None,
                 batch: int = 256) -> np.ndarray:
    """Decode raw codes in batches without gradients: (B, vertex_count or n, 3) float32 mm
    (only the first ``vertex_count`` vertices are computed)."""
    b = len(next(iter(codes.values())))
    out = []
    for s in range(0, b, batch):
        x = model.decode({k: v[s:s + batch] for k, v in codes.items()},
                         vertices=None if vertex_count is None else slice(0, vertex_count))
        out.append(x.numpy().astype(np.float32))
    return np.concatenate(out) if out else np.zeros((0, vertex_count or 0, 3), np.float32)


def sample_with_shared(model: FaceModel, anchors: dict[str, torch.Tensor], *, repeats: int, shared: tuple[str, ...],
                       generator: torch.Generator) -> dict[str, torch.Tensor]:
    """Fresh prior codes for ``repeats`` partners of each anchor (anchor-major, B * repeats
    rows) with the ``shared`` factors copied from their anchor; all other factors resampled."""
    n = len(next(iter(anchors.values())))
    fresh = model.sample_codes(n * repeats, generator=generator)
    for k in shared:
        fresh[k] = anchors[k].repeat_interleave(repeats, dim=0).clone()
    return fresh
