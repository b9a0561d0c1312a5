"""Refit the GAN bundle's emotion and viseme preset codes to the ICT data their names mean.

    cd training
    python -m mien_training.gan.preset_refit --bundle ../assets/models/ict-gan [--steps N] [--write]

What is optimised: only the ``code`` of each preset of group ``emotion`` (factor ``expression``, 20-d)
and ``viseme`` (factor ``viseme``, 10-d) whose name the corpus defines (``corpus.presets.arkit_presets``);
``neutral`` and ``viseme_sil`` (they define the reference) and the ``identity`` presets are left as
they are. The network is not retrained: the generator is the bundle's own (``bundles.gan.
load_bundle_generator``, the fp16-rounded weights of ``decoder.onnx`` in float32), frozen.

Objective, per preset p with factor f, code z (d,):

    L_p(z) = 1/K sum_k  1/E sum_{v < E} | D_k(z)_v - F_p,v |^2  +  lam sum_j max(0, |z_j - m_j| / s_j - B)^2

* reference codes of identity k (as ``evaluation.preset_fidelity`` defines them): every factor at its
  prior mean m, the expression factor at the ``neutral`` preset's code, identity = r_k;
* D_k(z) = G(reference_k with factor f = z) - G(reference_k), (n, 3) mm, and F_p the data field of
  the preset's name (``evaluation.preset_fidelity.data_fields``: its corpus recipe applied to the
  generic ICT units, corpus frame, (n, 3) mm); v runs over the evaluation region (the first E
  template vertices, the bundle's ``evaluation_region``). Units of L: mm^2 (mean squared vertex error);
* identities r_0 = prior mean and r_1..r_{K-1} drawn from the identity prior N(m, s^2) with
  ``RefitConfig.seed`` (so the preset stays right on other faces; the fidelity report's prior sweep
  draws its identities with another seed, 0, so it measures faces the refit did not see);
* the hinge (lam mm^2 per sigma^2) keeps the code within B = 3 prior std of the mean in every
  coordinate, the range the editor's sliders span; after the last step the code is clipped to that box
  (so the bound holds exactly) and rounded to float32 (what the manifest stores).

Adam (``RefitConfig.lr``, decayed linearly to a tenth over ``steps``), started from the preset's current
code; the lowest objective seen over the (clipped) iterates is kept, so a refit never ends worse than its
start. Deterministic: no random state beyond the seeded identity draws.

Computation: the generator is x = r + s (W2 LeakyReLU(W1 z + b1) + b2), so with h_k = LeakyReLU(W1 z_k + b1)
and dh = h_k(z) - h_k(reference), D_k = s W2_E dh over the evaluation rows and the squared error is
s^2 dh^T (W2_E^T W2_E) dh - 2 s dh . (W2_E^T F_p) + |F_p|^2: exactly the decoded objective (float64; the
test checks it against decoded faces), at the cost of a 512 x 512 product per face.

Presets and re-export: ``--write`` rewrites only the refit presets' ``code`` arrays in ``manifest.json``
(written as the exporter writes it, ``json.dumps(indent=2)`` + newline; a manifest in any other layout is
refused) and refreshes the cases of the Rust parity fixture ``training/tests/fixtures/gan_reference.json``
that apply a refit preset (codes, vertices, checksums from the same fp16-rounded generator; their
``fp16_vs_fp32_weights_max_abs_mm`` stays the export's figure for the former code, as the fp32 weights
are not in the repository, and the case says so). The manifest is the source of truth of the shipped
presets: re-exporting the shipped bundle (``test_gan_export``: generator read back from ``decoder.onnx``,
presets from the manifest) reproduces it byte for byte. An export from the training checkpoint
(``export.gan_bundle --run``) writes the training label codes again; run this refit (deterministic) after
it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import torch

from ..bundles.gan import BundleGenerator, load_bundle_generator

__all__ = ["RefitConfig", "RefitProblem", "PresetRefit", "REFIT_GROUPS", "KEEP", "refit_targets",
           "reference_codes", "build_problem", "objective", "decoded_objective", "refit_presets", "fidelity",
           "manifest_text", "write_preset_codes", "refresh_parity_fixture", "main"]

#: preset group -> factor whose code is refit
REFIT_GROUPS = {"emotion": "expression", "viseme": "viseme"}
#: presets that define the reference: never refit
KEEP = ("neutral", "viseme_sil")
DEFAULT_FIXTURE = Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "gan_reference.json"


@dataclass(frozen=True)
class RefitConfig:
    steps: int = 400            # Adam steps per preset
    lr: float = 0.05            # initial Adam step (code units), decayed linearly to lr / 10
    identities: int = 6         # identities drawn from the prior, besides the prior mean
    seed: int = 1               # of those draws (the fidelity report's prior sweep uses 0)
    bound: float = 3.0          # |z - mean| / std allowed per coordinate
    penalty: float = 10.0       # hinge weight, mm^2 per sigma^2 beyond the bound


@dataclass
class RefitProblem:
    """The frozen generator's terms that the objective needs, for one factor's presets (float64)."""

    factor: str
    names: list[str]
    init: np.ndarray            # (P, d) current codes
    mean: np.ndarray            # (d,) prior mean
    std: np.ndarray             # (d,) prior std
    w1: torch.Tensor            # (H, d) the factor's columns of fc1
    a: torch.Tensor             # (K, H) pre-activation of the reference faces without the factor's part
    h_ref: torch.Tensor         # (K, H) hidden activation of the reference faces
    gram: torch.Tensor          # (H, H) W2_E^T W2_E
    c: torch.Tensor             # (P, H) W2_E^T F_p
    f2: torch.Tensor            # (P,) |F_p|^2 over the evaluation region (mm^2)
    slope: float
    scale: float
    eval_vertices: int


@dataclass
class PresetRefit:
    name: str
    factor: str
    code_before: np.ndarray
    code_after: np.ndarray      # float32-rounded, within the bound
    loss_before: float          # objective (mm^2), penalty included
    loss_after: float
    history: list[float] = field(default_factory=list)   # objective every 25 steps


def refit_targets(presets: Sequence[Mapping], fields: Mapping[str, np.ndarray]) -> list[dict]:
    """The presets to refit: group emotion / viseme, not ``KEEP``, with a data field."""
    return [dict(p) for p in presets if p.get("group") in REFIT_GROUPS and p["name"] not in KEEP
            and p["name"] in fields and p["factor"] == REFIT_GROUPS[p["group"]]]


def reference_codes(bg: BundleGenerator, identities: np.ndarray) -> dict[str, np.ndarray]:
    """(K, d) codes per factor of the reference faces: prior means, expression = the ``neutral`` preset's
    code (when the bundle has one), identity = ``identities`` (K, d_id)."""
    k = len(identities)
    codes = {f: np.tile(np.asarray(m, np.float64), (k, 1)) for f, (m, _) in bg.priors.items()}
    neutral = next((p for p in bg.presets if p["name"] == "neutral"), None)
    if neutral is not None:
        codes[neutral["factor"]] = np.tile(np.asarray(neutral["code"], np.float64), (k, 1))
    codes["identity"] = np.asarray(identities, np.float64)
    return codes


def refit_identities(bg: BundleGenerator, config: RefitConfig) -> np.ndarray:
    """(1 + identities, d_id): the prior mean, then seeded draws from the identity prior."""
    m, s = bg.priors["identity"]
    draws = m + np.random.default_rng(config.seed).standard_normal((config.identities, len(m))) * s
    return np.concatenate([m[None], draws])


def _factor_columns(bg: BundleGenerator, factor: str) -> slice:
    dims = bg.generator.factor_dims
    start = 0
    for f, d in dims.items():
        if f == factor:
            return slice(start, start + d)
        start += d
    raise KeyError(factor)


def _leaky(x: torch.Tensor, slope: float) -> torch.Tensor:
    return torch.where(x >= 0, x, slope * x)


def _gram(bg: BundleGenerator, eval_vertices: int) -> torch.Tensor:
    w2 = bg.generator.fc2.weight.detach().double()[: 3 * eval_vertices]
    return w2.T @ w2


def build_problem(bg: BundleGenerator, presets: Sequence[Mapping], fields: Mapping[str, np.ndarray], *,
                  eval_vertices: int, identities: np.ndarray, gram: torch.Tensor | None = None) -> RefitProblem:
    """The objective's terms for ``presets`` (all of one factor) on the reference faces of ``identities``."""
    factors = {p["factor"] for p in presets}
    if len(factors) != 1:
        raise ValueError(f"presets of one factor expected, got {sorted(factors)}")
    factor = factors.pop()
    g = bg.generator
    cols = _factor_columns(bg, factor)
    w1 = g.fc1.weight.detach().double()
    b1 = g.fc1.bias.detach().double()
    ref = reference_codes(bg, identities)
    z = torch.from_numpy(np.concatenate([ref[f] for f in g.factor_dims], axis=1))
    pre = z @ w1.T + b1
    a = pre - z[:, cols] @ w1[:, cols].T
    slope = float(g.act.negative_slope)
    w2 = g.fc2.weight.detach().double()[: 3 * eval_vertices]
    f = torch.from_numpy(np.stack([np.asarray(fields[p["name"]], np.float64)[:eval_vertices].reshape(-1)
                                   for p in presets]))
    m, s = bg.priors[factor]
    return RefitProblem(factor=factor, names=[p["name"] for p in presets],
                        init=np.stack([np.asarray(p["code"], np.float64) for p in presets]),
                        mean=np.asarray(m, np.float64), std=np.asarray(s, np.float64), w1=w1[:, cols].contiguous(),
                        a=a, h_ref=_leaky(pre, slope), gram=gram if gram is not None else _gram(bg, eval_vertices),
                        c=f @ w2, f2=(f * f).sum(1), slope=slope, scale=float(g.scale), eval_vertices=eval_vertices)


def _penalty(prob: RefitProblem, codes: torch.Tensor, config: RefitConfig) -> torch.Tensor:
    m, s = torch.from_numpy(prob.mean), torch.from_numpy(prob.std)
    excess = torch.clamp((codes - m).abs() / s - config.bound, min=0.0)
    return config.penalty * (excess ** 2).sum(-1)


def objective(prob: RefitProblem, codes: torch.Tensor, config: RefitConfig = RefitConfig(), *,
              with_penalty: bool = True) -> torch.Tensor:
    """(P,) L_p of ``codes`` (P, d) float64, mm^2 (the module doc's objective)."""
    h = _leaky(prob.a[None] + (codes @ prob.w1.T)[:, None], prob.slope)            # (P, K, H)
    dh = h - prob.h_ref[None]
    s = prob.scale
    quad = torch.einsum("pkh,hg,pkg->pk", dh, prob.gram, dh)
    err = s * s * quad - 2 * s * torch.einsum("pkh,ph->pk", dh, prob.c) + prob.f2[:, None]
    loss = err.mean(1) / prob.eval_vertices
    return loss + _penalty(prob, codes, config) if with_penalty else loss


def decoded_objective(bg: BundleGenerator, preset: Mapping, code: np.ndarray, field_: np.ndarray, *,
                      eval_vertices: int, identities: np.ndarray) -> float:
    """The data term of L_p computed from decoded faces (no penalty): for tests and checks."""
    ref = reference_codes(bg, identities)
    alt = dict(ref)
    alt[preset["factor"]] = np.tile(np.asarray(code, np.float64), (len(identities), 1))
    with torch.no_grad():
        x0, x1 = (bg.generator(*(torch.from_numpy(c[f]).float() for f in bg.generator.factor_dims)).double()
                  for c in (ref, alt))
    d = (x1 - x0)[:, :eval_vertices] - torch.from_numpy(np.asarray(field_, np.float64)[:eval_vertices])
    return float((d ** 2).sum(-1).mean())


def _clip(prob: RefitProblem, codes: torch.Tensor, config: RefitConfig) -> torch.Tensor:
    m, s = torch.from_numpy(prob.mean), torch.from_numpy(prob.std)
    return torch.minimum(torch.maximum(codes, m - config.bound * s), m + config.bound * s)


def _as_stored(codes: torch.Tensor) -> torch.Tensor:
    """Rounded to float32, as the manifest stores a code."""
    return codes.detach().float().double()


def refit_presets(prob: RefitProblem, config: RefitConfig = RefitConfig()) -> list[PresetRefit]:
    """Adam on every preset of ``prob`` (each preset's loss depends only on its own code, and Adam is
    per coordinate: one optimiser over the sum is the same as one per preset)."""
    z = torch.tensor(prob.init, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([z], lr=config.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda i: 1.0 - 0.9 * min(i, config.steps) / max(config.steps, 1))
    with torch.no_grad():
        start = _as_stored(torch.from_numpy(prob.init))
        loss0 = objective(prob, start, config)
    best, best_loss = start.clone(), loss0.clone()
    hist: list[list[float]] = [loss0.tolist()]
    for i in range(config.steps):
        opt.zero_grad()
        loss = objective(prob, z, config)
        loss.sum().backward()
        opt.step()
        sched.step()
        with torch.no_grad():
            cand = _as_stored(_clip(prob, z, config))
            lc = objective(prob, cand, config)
            better = lc < best_loss
            best[better], best_loss[better] = cand[better], lc[better]
            if (i + 1) % 25 == 0 or i + 1 == config.steps:
                hist.append(lc.tolist())
    return [PresetRefit(name=n, factor=prob.factor, code_before=prob.init[j].copy(), code_after=best[j].numpy().copy(),
                        loss_before=float(loss0[j]), loss_after=float(best_loss[j]), history=[h[j] for h in hist])
            for j, n in enumerate(prob.names)]


def fidelity(bg: BundleGenerator, preset: Mapping, code: np.ndarray, field_: np.ndarray, *, eval_vertices: int,
             identity: np.ndarray | None = None) -> dict:
    """cosine, amplitude ratio (largest vertex displacement, the preset's / the data's) and amplitude (mm)
    of the preset with ``code`` at intensity 1 on one identity (default the prior mean), over the
    evaluation region (the definitions of ``evaluation.preset_fidelity``)."""
    idn = bg.priors["identity"][0] if identity is None else identity
    ref = reference_codes(bg, np.asarray(idn, np.float64)[None])
    alt = dict(ref)
    alt[preset["factor"]] = np.asarray(code, np.float64)[None]
    with torch.no_grad():
        x0, x1 = (bg.generator(*(torch.from_numpy(c[f]).float() for f in bg.generator.factor_dims))[0].double().numpy()
                  for c in (ref, alt))
    d, u = (x1 - x0)[:eval_vertices], np.asarray(field_, np.float64)[:eval_vertices]
    den = float(np.linalg.norm(d) * np.linalg.norm(u))
    amp, uamp = float(np.linalg.norm(d, axis=-1).max()), float(np.linalg.norm(u, axis=-1).max())
    return {"cosine": float((d.ravel() @ u.ravel()) / den) if den > 0 else float("nan"),
            "ratio": amp / uamp if uamp > 0 else float("nan"), "amplitude_mm": amp, "data_mm": uamp}


# ---------------------------------------------------------------- writing

def manifest_text(manifest: Mapping) -> str:
    """The manifest as ``export.gan_bundle.write_gan_bundle`` writes it."""
    return json.dumps(manifest, indent=2, allow_nan=False) + "\n"


def write_preset_codes(bundle: Path, codes: Mapping[str, np.ndarray]) -> dict[str, list[float]]:
    """Replace the ``code`` of the presets named in ``codes`` in ``bundle/manifest.json`` (float32 values,
    as the exporter stores them) and say so in their ``description``; nothing else changes. Returns the former codes. ``ValueError`` for a
    manifest not in the exporter's layout, an unknown preset, or a code of the wrong shape / not finite."""
    path = Path(bundle) / "manifest.json"
    text = path.read_text()
    man = json.loads(text)
    if manifest_text(man) != text:
        raise ValueError(f"{path} is not in the exporter's layout (json.dumps(indent=2) + newline): not rewritten")
    by_name = {p["name"]: p for p in man["presets"]}
    dims = {f["name"]: f["dim"] for f in man["factors"]}
    old = {}
    for name, code in codes.items():
        if name not in by_name:
            raise ValueError(f"{path}: no preset {name!r}")
        c = np.asarray(code, np.float32).astype(np.float64)
        p = by_name[name]
        if c.shape != (dims[p["factor"]],) or not np.all(np.isfinite(c)):
            raise ValueError(f"preset {name}: code of shape {c.shape} (or not finite) for factor {p['factor']}")
        old[name] = p["code"]
        p["code"] = [float(x) for x in c]
        label = name.removeprefix("viseme_")
        p["description"] = (f"{'viseme' if p['factor'] == 'viseme' else 'emotion'} {label}: code fitted to the corpus recipe"
                            " on the ICT shapes by gan.preset_refit (from the training label code)"
                            + ("; intensity t scales it" if p["factor"] != "viseme" else ""))
    path.write_text(manifest_text(man))
    return old


def refresh_parity_fixture(bundle: Path, fixture: Path, bg: BundleGenerator | None = None) -> list[str]:
    """Bring the Rust parity fixture (``export.gan_parity``) in line with the manifest's preset codes: every
    case that names a preset whose code differs from the case's gets that code, and its vertices and
    checksums are recomputed with the bundle's generator (the fp16-rounded weights, float32 arithmetic, as
    ``write_parity_fixture``); ONNX Runtime must agree within the fixture's tolerance. The fp16-vs-fp32
    figure of such a case is the export's (former code; the fp32 weights are not at hand), and the case
    records that. Updates the fixture's manifest sha256. Returns the names of the refreshed cases."""
    import hashlib

    from ..bundles.ort import ort_session
    from ..export.gan_checks import run_torch

    bundle, fixture = Path(bundle), Path(fixture)
    doc = json.loads(fixture.read_text())
    man = json.loads((bundle / "manifest.json").read_text())
    by_name = {p["name"]: p for p in man["presets"]}
    bg = bg if bg is not None else load_bundle_generator(bundle)
    factors = list(doc["factors"])
    idx = np.asarray(doc["vertex_indices"], np.int64)
    sess = ort_session(bundle / "decoder.onnx")
    changed = []
    for case in doc["cases"]:
        stale = {f: n for f, n in case["presets"].items()
                 if [float(v) for v in np.asarray(by_name[n]["code"], np.float32)] != case["codes"][f]}
        if not stale:
            continue
        for f, n in stale.items():
            case["codes"][f] = [float(v) for v in np.asarray(by_name[n]["code"], np.float32).astype(np.float64)]
        codes = {f: np.asarray(case["codes"][f], np.float32)[None] for f in factors}
        x16 = run_torch(bg.generator, codes)[0].astype(np.float64)
        y = sess.run(None, codes)[0][0]
        err = float(np.abs(y - x16).max())
        if err >= doc["tolerance_mm"]:
            raise ValueError(f"case {case['name']}: ONNX Runtime vs PyTorch {err} mm >= tolerance {doc['tolerance_mm']}")
        flat = x16.reshape(-1)
        case["vertices"] = [[round(float(v), 6) for v in x16[i]] for i in idx]
        case["checksum_sum"] = float(flat.sum())
        case["checksum_abs_sum"] = float(np.abs(flat).sum())
        case["checksum_weighted"] = float((flat * np.arange(1, flat.size + 1) / flat.size).sum())
        case["refit"] = ("codes of " + ", ".join(sorted(stale.values())) + " from gan.preset_refit; "
                         "fp16_vs_fp32_weights_max_abs_mm measured at export with the former codes")
        changed.append(case["name"])
    doc["sha256"]["manifest.json"] = hashlib.sha256((bundle / "manifest.json").read_bytes()).hexdigest()
    fixture.write_text(json.dumps(doc, separators=(",", ":")) + "\n")
    return changed


# ---------------------------------------------------------------- CLI

def _unit_fields(small: bool) -> tuple[dict[str, np.ndarray], int]:
    from ..evaluation.preset_fidelity import data_fields, load_unit_data

    data = load_unit_data(small=small, held_out=False)
    return data_fields(data.names, data.units), data.eval_vertices


def run_refit(bg: BundleGenerator, fields: Mapping[str, np.ndarray], *, eval_vertices: int,
              config: RefitConfig = RefitConfig()) -> list[PresetRefit]:
    """Refit every target preset of the bundle (``refit_targets``), factor by factor."""
    targets = refit_targets(bg.presets, fields)
    ids = refit_identities(bg, config)
    gram = _gram(bg, eval_vertices)
    out = []
    for factor in dict.fromkeys(p["factor"] for p in targets):
        prob = build_problem(bg, [p for p in targets if p["factor"] == factor], fields, eval_vertices=eval_vertices,
                             identities=ids, gram=gram)
        out += refit_presets(prob, config)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mien_training.gan.preset_refit", description=__doc__.split("\n")[0])
    ap.add_argument("--bundle", type=Path, required=True, help="a GAN bundle folder (kind gan)")
    ap.add_argument("--steps", type=int, default=RefitConfig.steps)
    ap.add_argument("--lr", type=float, default=RefitConfig.lr)
    ap.add_argument("--identities", type=int, default=RefitConfig.identities,
                    help="identities drawn from the prior, besides the prior mean")
    ap.add_argument("--seed", type=int, default=RefitConfig.seed)
    ap.add_argument("--full-corpus", action="store_true",
                    help="ICT units of the full corpus (default: the small one; the generic units are the same)")
    ap.add_argument("--write", action="store_true", help="rewrite the refit presets' codes in manifest.json "
                                                         "and refresh the parity fixture")
    ap.add_argument("--fixture", type=Path, default=DEFAULT_FIXTURE)
    ap.add_argument("--json", type=Path, help="also write the per-preset results here")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    cfg = RefitConfig(steps=a.steps, lr=a.lr, identities=a.identities, seed=a.seed)
    try:
        bg = load_bundle_generator(a.bundle)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    fields, e = _unit_fields(small=not a.full_corpus)
    region = int(bg.manifest["template"]["evaluation_region"]["vertex_count"])
    if region != e:
        print(f"error: bundle evaluation region {region} vertices, corpus {e}", file=sys.stderr)
        return 1
    t1 = time.perf_counter()
    results = run_refit(bg, fields, eval_vertices=e, config=cfg)
    t_fit = time.perf_counter() - t1
    rows = []
    print(f"{'preset':<12} {'rms mm before':>13} {'after':>7} | {'cos before':>10} {'after':>7} | "
          f"{'ratio before':>12} {'after':>7} | max |z-m|/s")
    for r in results:
        p = next(q for q in bg.presets if q["name"] == r.name)
        fb = fidelity(bg, p, r.code_before, fields[r.name], eval_vertices=e)
        fa = fidelity(bg, p, r.code_after, fields[r.name], eval_vertices=e)
        m, s = bg.priors[r.factor]
        zmax = float(np.max(np.abs(r.code_after - m) / s))
        rows.append({"name": r.name, "factor": r.factor, "loss_before_mm2": r.loss_before, "loss_after_mm2": r.loss_after,
                     "before": fb, "after": fa, "max_sigma_after": zmax, "history_mm2": r.history,
                     "code_after": [float(x) for x in r.code_after]})
        print(f"{r.name:<12} {np.sqrt(r.loss_before):>13.3f} {np.sqrt(r.loss_after):>7.3f} | {fb['cosine']:>10.3f} "
              f"{fa['cosine']:>7.3f} | {fb['ratio']:>12.2f} {fa['ratio']:>7.2f} | {zmax:.2f}")
    cb = np.median([x["before"]["cosine"] for x in rows])
    ca = np.median([x["after"]["cosine"] for x in rows])
    print(f"median cosine at the prior mean: {cb:.3f} -> {ca:.3f}; refit {t_fit:.1f} s "
          f"({cfg.steps} steps, {1 + cfg.identities} identities), total {time.perf_counter() - t0:.1f} s")
    if a.json:
        a.json.write_text(json.dumps({"config": cfg.__dict__, "refit_seconds": t_fit, "median_cosine_before": cb,
                                      "median_cosine_after": ca, "presets": rows}, indent=2) + "\n")
    if a.write:
        if not ca > cb:
            print("not written: the refit does not improve the median cosine", file=sys.stderr)
            return 1
        write_preset_codes(a.bundle, {r.name: r.code_after for r in results})
        print(f"wrote {a.bundle / 'manifest.json'} ({len(results)} preset codes)")
        if a.fixture.is_file():
            changed = refresh_parity_fixture(a.bundle, a.fixture, bg)
            print(f"refreshed {a.fixture}: {len(changed)} cases ({', '.join(changed)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
