"""Code leakage by ground truth: how much of the ICT identity / expression weights each latent code moves.

Objective: ``decoupling_ground_truth`` says *whether* a shared code pins a factor (one ratio per
side); this says *which* code is responsible when it does not. For each latent factor f of a model,
n anchor codes are drawn from the prior and each gets m partners in which only f is resampled
(every other code copied from the anchor). The faces are decoded and read out with the least-squares
ICT read-out (``IctReadout``: x - mu = A w_id + B w_exp + r, 100 identity and 53 expression
weights). Per quantity q:

    share_f(q) = sum_k mean_anchors Var_partners(q_k) / sum_k Var_all(q_k)

the fraction of q's variance over independent prior samples (n x m fresh codes) that resampling f
alone produces (``Var`` with ddof = 1). Quantities, each summed over its components k:

* ``identity_weights`` / ``expression_weights``: w_id, w_exp (the space of
  ``decoupling_ground_truth``; every weight counts the same, so small modes weigh as much as the
  jaw);
* ``identity_mm`` / ``expression_mm`` / ``residual_mm``: the read-out's identity part A w_id, its
  expression part B w_exp and what the ICT span does not explain, r, as vertex coordinates (mm):
  every mode weighted by how far it moves the face.

For codes that act additively and independently (the linear model) the shares of the factors sum to
1 per quantity; a perfectly decoupled model has share 1 for the identity code and 0 for the
expression codes in the identity quantities, and the reverse. Interactions (the multilinear model, a
GAN) let the shares sum to more than 1. Next to the shares: the rms of each mm part over independent
samples (sqrt(total variance / n_v)), to compare with the corpus'.

Floor: the corpus' complete training tensor (identities x expressions, ground-truth weights of the
other factor exactly constant): the identity row is the variance across identities at a fixed
expression, the expression row across expressions at a fixed identity, so its off-diagonal shares
are what the read-out itself adds.

Shapes/units: faces (B, n_v, 3) mm (the read-out uses the first ``readout.region`` vertices);
ICT weights unitless (identity: prior-std units, expression: blend weights 0..1); the mm parts are
(B, 3 region) coordinates in mm; rms in mm per vertex (n_v = ``readout.region``); shares in [0, ~1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .decoupling_ground_truth import IctReadout
from .face_models import FaceModel, decode_numpy, sample_with_shared

__all__ = ["CodeLeakageConfig", "ShareEstimate", "QUANTITIES", "variance_share", "readout_parts",
           "model_code_leakage", "data_code_leakage", "part_rms"]


@dataclass(frozen=True, kw_only=True)
class CodeLeakageConfig:
    # 200 x 10: seed-to-seed changes of the GAN's shares ~3 points; the multilinear model's
    # identity -> expression share is heavy-tailed (43-68 % over seeds at 50 anchors), hence the
    # standard error next to every share
    anchors: int = 200      # n anchor codes per factor
    partners: int = 10      # m partners per anchor (only the factor resampled)
    seed: int = 0


@dataclass(frozen=True, kw_only=True)
class ShareEstimate:
    share: float            # mean within-group variance / reference variance
    standard_error: float   # of the share, over the groups (the reference variance taken as exact)


def variance_share(grouped: np.ndarray, reference: np.ndarray) -> ShareEstimate:
    """``grouped`` (G, m, k): m samples per group; ``reference`` (N, k): independent samples.
    Sum over the k columns of the mean within-group variance, over the sum of the reference
    variances (both ddof = 1)."""
    if grouped.shape[1] < 2 or len(reference) < 2 or len(grouped) < 2:
        raise ValueError("variance needs at least two groups, two samples per group and two reference samples")
    per_group = grouped.var(axis=1, ddof=1).sum(axis=1)          # (G,)
    total = max(float(reference.var(axis=0, ddof=1).sum()), 1e-12)
    return ShareEstimate(share=float(per_group.mean() / total),
                         standard_error=float(per_group.std(ddof=1) / np.sqrt(len(per_group)) / total))


QUANTITIES = ("identity_weights", "expression_weights", "identity_mm", "expression_mm", "residual_mm")


def readout_parts(readout: IctReadout, faces: np.ndarray) -> dict[str, np.ndarray]:
    """The read-out of faces (B, n_v, 3) mm: each of ``QUANTITIES`` as a (B, k) float64 array."""
    wi, we = readout(faces)
    x = np.asarray(faces[:, :readout.region], np.float64).reshape(len(faces), -1) - readout.mu
    a, b = readout.modes[:readout.d_id], readout.modes[readout.d_id:]
    pid, pexp = wi @ a, we @ b
    return {"identity_weights": wi, "expression_weights": we, "identity_mm": pid, "expression_mm": pexp,
            "residual_mm": x - pid - pexp}


def _split(est: dict[str, dict[str, ShareEstimate]]) -> dict:
    """{"shares": {f: {q: share}}, "standard_errors": {f: {q: se}}} (JSON-friendly)."""
    return {"shares": {f: {q: e.share for q, e in d.items()} for f, d in est.items()},
            "standard_errors": {f: {q: e.standard_error for q, e in d.items()} for f, d in est.items()}}


def _rms(a: np.ndarray, *, region: int) -> float:
    """Rms per vertex (mm) of (B, 3 region) coordinates."""
    return float(np.sqrt((a ** 2).sum(axis=1).mean() / region))


def _rms_mm(parts: dict[str, np.ndarray], *, region: int) -> dict[str, float]:
    return {q: float(np.sqrt(parts[q].var(axis=0, ddof=1).sum() / region)) for q in QUANTITIES if q.endswith("_mm")}


def model_code_leakage(model: FaceModel, readout: IctReadout, *, config: CodeLeakageConfig) -> dict:
    """{"shares": {factor: {quantity: share}}, "standard_errors": (the same keys), "rms_mm": {part: mm},
    "anchors", "partners"}."""
    g = torch.Generator().manual_seed(config.seed)
    n, m = config.anchors, config.partners
    ref = readout_parts(readout, decode_numpy(model, model.sample_codes(n * m, generator=g),
                                              vertex_count=readout.region))
    shares: dict[str, dict[str, ShareEstimate]] = {}
    for f in model.factor_dims:
        anchors = model.sample_codes(n, generator=g)
        keep = tuple(k for k in model.factor_dims if k != f)
        codes = sample_with_shared(model, anchors, repeats=m, shared=keep, generator=g)
        w = readout_parts(readout, decode_numpy(model, codes, vertex_count=readout.region))
        shares[f] = {q: variance_share(w[q].reshape(n, m, -1), ref[q]) for q in QUANTITIES}
    return {**_split(shares), "rms_mm": _rms_mm(ref, region=readout.region), "anchors": n, "partners": m}


def part_rms(readout: IctReadout, faces: np.ndarray) -> dict[str, float]:
    """Rms per vertex (mm) of the read-out's expression part of faces (B, n_v, 3): about zero
    (``expression_mm``, how far from the ICT neutral) and about their mean (``expression_mm_spread``),
    and of the off-span residual (``residual_mm``). For faces that should be neutral (a "neutral"
    preset on many identities, the corpus' neutral faces)."""
    p, r = readout_parts(readout, faces), readout.region
    return {"expression_mm": _rms(p["expression_mm"], region=r),
            "expression_mm_spread": _rms(p["expression_mm"] - p["expression_mm"].mean(0), region=r),
            "residual_mm": _rms(p["residual_mm"], region=r), "faces": int(len(faces))}


def data_code_leakage(vertices: np.ndarray, *, tensor_shape: tuple[int, int], readout: IctReadout) -> dict:
    """The floor on the corpus tensor (first I * E rows of ``vertices``, identity-major)."""
    ni, ne = tensor_shape
    chunks = [readout_parts(readout, np.asarray(vertices[s:min(s + 500, ni * ne)])) for s in range(0, ni * ne, 500)]
    flat = {q: np.concatenate([c[q] for c in chunks]) for q in QUANTITIES}
    grid = {q: flat[q].reshape(ni, ne, -1) for q in QUANTITIES}
    # identity row: across identities at a fixed expression (groups = expressions)
    shares = {"identity": {q: variance_share(np.swapaxes(grid[q], 0, 1), flat[q]) for q in QUANTITIES},
              "expression": {q: variance_share(grid[q], flat[q]) for q in QUANTITIES}}
    return {**_split(shares), "rms_mm": _rms_mm(flat, region=readout.region), "tensor_shape": [int(ni), int(ne)]}
