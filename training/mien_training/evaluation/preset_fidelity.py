"""How far a bundle's presets and sliders move the face, against the ICT data they name.

Objective: measurement only. For a mien bundle (``assets/models/ict-mae``, ``ict-linear``,
``ict-gan``) decoded as shipped (``decoder.onnx`` through ONNX Runtime, CPU, one thread), with the
manifest's factor priors and presets, measure each preset's displacement field and compare it with
the ICT Face Model's own shapes, so that a change is judged against the data, not against itself.

Definitions (as the editor applies a preset):

* Reference face: the prior mean for every factor, except that a preset named ``neutral``
  (group ``emotion``) sets its factor to that code; the identity factor is the prior mean unless an
  identity code is given (prior draws, held-out identities).
* Preset at intensity t: the preset's factor set to ``mean + t (code - mean)``; displacement
  d = face(preset) - face(reference), (n, 3) mm. Other factors stay at the reference (for the GAN's
  viseme presets the expression factor stays at the neutral code).
* Data counterpart of a preset: the corpus' meaning of its name (``corpus.presets.arkit_presets``:
  an ARKit unit at weight 1, mouthClose with jawOpen; an emotion's apex recipe; a viseme's recipe)
  applied to the ICT units: the generic ICT units (corpus frame) at the prior-mean identity and
  for identities drawn from the prior; an identity's own transferred units (``corpus.rigs``) for
  held-out corpus identities.
* Cosine: between the two fields flattened over the evaluation region (the narrow face).
  Amplitude: the largest vertex displacement norm over the evaluation region; ratio = the preset's
  / the data's. Still vertices: template vertices (all of them) that the data field moves by less
  than ``STILL_MM``; "still motion" = the preset's largest displacement there.
* Mouth-corner lift (``happiness``): mean +y displacement of the two vertices that mouthSmile_L / _R
  move most, against mouthSmile_L + _R at weight 1.
* Sliders: each dimension of each non-identity factor at prior mean +-3 std (all else at the
  prior mean): its amplitude; for a factor with ARKit ``component_names`` the data's is that unit at
  weight 1 (the corpus' largest weight). Data scale: a full smile and jawOpen.
* Fit to held-out plain-ICT faces (``evaluation.held_out_fit``): for bundles with native
  multilinear tensors.

Shapes/units: faces (B, n, 3) float32 mm, n = 9409 template vertices; codes (B, dim) per factor.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

__all__ = ["Factor", "Preset", "Bundle", "UnitData", "PresetFidelity", "CornerLift", "SliderReach",
           "DataReference", "IdentitySweep", "BundleFidelity", "load_bundle", "load_unit_data", "units_check",
           "reference_codes", "preset_displacement", "data_fields", "measure_bundle", "identity_sweep",
           "fit_identity_codes", "data_reference", "goals", "card_section", "render_markdown", "main",
           "COSINE_MIN", "RATIO_RANGE", "PRIOR_RATIO_MAX", "STILL_MM", "STILL_MOTION_MAX_MM", "CORNER_LIFT_MIN_MM",
           "FIT_MAX_MM"]

SIGMA = 3.0
SMILE = ("mouthSmile_L", "mouthSmile_R")
# the goals of issue 24
COSINE_MIN = 0.95
RATIO_RANGE = (0.9, 1.1)
PRIOR_RATIO_MAX = 1.25
STILL_MM = 0.5
STILL_MOTION_MAX_MM = 1.0
CORNER_LIFT_MIN_MM = 9.5
FIT_MAX_MM = 0.36
CARD_BEGIN = "<!-- preset-fidelity:begin -->"
CARD_END = "<!-- preset-fidelity:end -->"


@dataclass(frozen=True)
class Factor:
    name: str
    mean: np.ndarray   # (dim,)
    std: np.ndarray    # (dim,)
    component_names: tuple[str, ...] = ()


@dataclass(frozen=True)
class Preset:
    name: str
    group: str
    factor: str
    code: np.ndarray   # (dim,)


@dataclass
class Bundle:
    """What the measurement needs of a bundle: factors with priors, presets, a decoder (codes -> (B, n, 3) mm)."""

    name: str
    factors: list[Factor]
    presets: list[Preset]
    decode: Callable[[dict[str, np.ndarray]], np.ndarray]
    path: Path | None = None

    def factor(self, name: str) -> Factor:
        return next(f for f in self.factors if f.name == name)


@dataclass
class UnitData:
    names: list[str]
    units: np.ndarray          # (53, n, 3) mm, generic ICT unit deltas at weight 1 (corpus frame)
    eval_vertices: int         # evaluation region = vertices 0..eval_vertices-1
    template: np.ndarray | None = None   # (n, 3) mm, the corpus template (generic neutral)
    held_out: object | None = None       # corpus.rigs.IdentityRigs of held-out identities, or None
    held_out_source: str = ""
    corpus: object | None = None         # the corpus (own units of any neutral face: corpus.rigs.rigs_for_neutrals)


@dataclass
class PresetFidelity:
    name: str
    group: str
    factor: str
    amplitude_mm: float
    data_amplitude_mm: float | None = None
    cosine: float | None = None
    amplitude_ratio: float | None = None
    still_motion_mm: float | None = None


@dataclass
class CornerLift:
    vertices: list[int]
    model_mm: float
    data_mm: float


@dataclass
class SliderReach:
    factor: str
    dim: int
    amplitude_mm: float                  # at mean + sigma std
    minus_amplitude_mm: float            # at mean - sigma std
    name: str = ""
    data_amplitude_mm: float | None = None


@dataclass
class DataReference:
    full_smile_mm: float       # amplitude of mouthSmile_L + mouthSmile_R
    jaw_open_mm: float


@dataclass
class IdentitySweep:
    """Presets on many identities: per identity the worst preset."""

    source: str                          # description
    population: str                      # "prior" | "held-out"
    reference: str                       # "generic" (ICT units) | "own" (the face's own transferred units)
    identities: int
    presets: int
    worst_ratio_median: float | None
    worst_ratio_max: float | None
    ratio_min: float | None
    cosine_min: float | None
    cosine_median: float | None
    still_motion_max_mm: float | None
    still_motion_median_mm: float | None
    worst: list[dict] = field(default_factory=list)     # the 5 largest ratios: identity, preset, ratio
    ict_fit_residual_max_mm: float | None = None          # own units: how well ICT reproduces the faces


@dataclass
class BundleFidelity:
    bundle: str
    reference: str
    presets: list[PresetFidelity]
    corner_lift: CornerLift | None
    sliders: list[SliderReach]
    summary: dict = field(default_factory=dict)
    sweeps: list[IdentitySweep] = field(default_factory=list)
    fit: dict | None = None


# ---------------------------------------------------------------- loading

def load_bundle(path: Path, *, threads: int = 1) -> Bundle:
    """A bundle's ``decoder.onnx`` (ONNX Runtime) with the manifest's factors and presets."""
    from ..bundles.ort import ort_session

    path = Path(path)
    man = json.loads((path / "manifest.json").read_text())
    session = ort_session(path / "decoder.onnx", threads=threads)
    inputs = [i.name for i in session.get_inputs()]
    factors = [Factor(f["name"], np.asarray(f["prior"]["mean"], np.float64), np.asarray(f["prior"]["std"], np.float64),
                      tuple(f.get("component_names", ()))) for f in man["factors"]]
    presets = [Preset(p["name"], p.get("group", ""), p["factor"], np.asarray(p["code"], np.float64))
               for p in man.get("presets", [])]

    def decode(codes: dict[str, np.ndarray]) -> np.ndarray:
        b = len(next(iter(codes.values())))
        out = []
        for s in range(0, b, 64):
            feed = {k: np.asarray(codes[k][s:s + 64], np.float32) for k in inputs}
            out.append(np.asarray(session.run(None, feed)[0], np.float32))
        return np.concatenate(out)

    return Bundle(name=man.get("id", path.name), factors=factors, presets=presets, decode=decode, path=path)


def load_unit_data(*, small: bool = True, held_out: bool = True) -> UnitData:
    """The corpus' ICT units, and the rigs of its test identities (the small test corpus: the same ICT
    shapes, two test identities; the full corpus: twenty)."""
    from ..corpus.rigs import identity_rigs
    from ..mae.corpus_adapter import load_mae_data

    d = load_mae_data(small=small)
    rigs, src = None, ""
    if held_out:
        ids = np.nonzero(np.asarray(d.corpus.identity_split) == "test")[0]
        rigs = identity_rigs(d.corpus, ids)
        src = f"{len(ids)} test identities of the {'small' if small else 'full'} corpus"
    return UnitData(names=list(d.arkit_names), units=np.asarray(d.arkit_units, np.float64), eval_vertices=int(d.eval_vertices),
                    template=np.asarray(d.template_vertices, np.float64), held_out=rigs, held_out_source=src,
                    corpus=d.corpus)


def units_check(data: UnitData, ict_path: Path | None = None, *, bundle: Path | None = None,
                template: np.ndarray | None = None) -> dict:
    """The corpus units against ICT's raw expression shapes: the best rotation between them (the
    corpus frame's gauge) and the residual after it. Amplitudes are rotation-invariant; a gauge
    difference of theta changes a cosine by at most about theta (radians). With ``bundle`` and
    ``template``: the largest distance between the bundle's template.obj and it (same frame: ~0)."""
    from .. import default_ict_path
    from ..corpus.ict import load_ict

    ict = load_ict(path=ict_path or default_ict_path())
    n = data.units.shape[1]
    raw = np.asarray(ict.expression_modes[:, :n], np.float64)
    names_match = list(ict.expression_names) == list(data.names)
    a, b = raw.reshape(-1, 3), data.units.reshape(-1, 3)
    u, _, vt = np.linalg.svd(a.T @ b)
    r = u @ np.diag([1, 1, np.sign(np.linalg.det(u @ vt))]) @ vt
    resid = np.linalg.norm(a @ r - b, axis=1)
    angle = float(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))
    na, nb = np.linalg.norm(a, axis=1).max(), np.linalg.norm(b, axis=1).max()
    out = {"names_match_ict": names_match, "rotation_deg": angle, "max_residual_mm": float(resid.max()),
           "max_norm_ratio": float(nb / na)}
    if bundle is not None and template is not None:
        from ..corpus.ict import read_obj

        t = np.asarray(read_obj(Path(bundle) / "template.obj", positions_only=True), np.float64)
        out["bundle_template_max_diff_mm"] = float(np.abs(t - np.asarray(template, np.float64)).max())
    return out


# ---------------------------------------------------------------- measurement

def _amp(d: np.ndarray) -> float:
    return float(np.linalg.norm(d, axis=-1).max())


def _cos(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a.ravel(), b.ravel()
    den = float(np.linalg.norm(a) * np.linalg.norm(b))
    return float(a @ b / den) if den > 0 else float("nan")


def reference_codes(bundle: Bundle, identity: np.ndarray | None = None) -> tuple[dict[str, np.ndarray], str]:
    """(codes (dim,) per factor, description) of the reference face."""
    codes = {f.name: f.mean.copy() for f in bundle.factors}
    desc = "prior mean (no neutral preset)"
    neutral = next((p for p in bundle.presets if p.name == "neutral"), None)
    if neutral is not None:
        codes[neutral.factor] = neutral.code.copy()
        desc = f"neutral preset ({neutral.factor} factor), other factors at the prior mean"
    if identity is not None:
        codes["identity"] = np.asarray(identity, np.float64)
    return codes, desc


def _batch(rows: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.stack([r[k] for r in rows]) for k in rows[0]}


def _preset_codes(bundle: Bundle, ref: dict[str, np.ndarray], p: Preset, t: float) -> dict[str, np.ndarray]:
    m = bundle.factor(p.factor).mean
    c = dict(ref)
    c[p.factor] = m + t * (p.code - m)
    return c


def preset_displacement(bundle: Bundle, preset: Preset, *, t: float = 1.0) -> np.ndarray:
    """d(t) = face(preset at t) - face(reference): (n, 3) mm."""
    ref, _ = reference_codes(bundle)
    x = bundle.decode(_batch([ref, _preset_codes(bundle, ref, preset, t)]))
    return x[1].astype(np.float64) - x[0].astype(np.float64)


def data_fields(names: Sequence[str], units: np.ndarray) -> dict[str, np.ndarray]:
    """{preset name: (n, 3) mm} the data's displacement of every preset name the corpus defines."""
    from ..corpus.presets import arkit_presets

    u = np.asarray(units, np.float64)
    return {p["name"]: np.einsum("k,kvc->vc", p["code"], u) for p in arkit_presets(names, partial=True)
            if p["name"] != "neutral"}


def _corners(data: UnitData) -> list[int]:
    e = data.eval_vertices
    return [int(np.linalg.norm(data.units[data.names.index(s), :e], axis=-1).argmax()) for s in SMILE]


def data_reference(data: UnitData) -> DataReference:
    e = data.eval_vertices
    smile = sum(data.units[data.names.index(s), :e] for s in SMILE)
    return DataReference(full_smile_mm=_amp(smile), jaw_open_mm=_amp(data.units[data.names.index("jawOpen"), :e]))


def _pct(x: Sequence[float], q: float) -> float | None:
    x = [v for v in x if v is not None and np.isfinite(v)]
    return float(np.percentile(x, q)) if x else None


def _expression_presets(bundle: Bundle, identity_factors: tuple[str, ...]) -> list[Preset]:
    return [p for p in bundle.presets if p.name != "neutral" and p.factor not in identity_factors]


def _compare(d: np.ndarray, u: np.ndarray, e: int) -> tuple[float, float, float, float]:
    """(data amplitude, cosine, ratio, still motion) of a displacement d against a data field u, (n, 3)."""
    ua = _amp(u[:e])
    still = np.linalg.norm(u, axis=-1) < STILL_MM
    sm = float(np.linalg.norm(d[still], axis=-1).max()) if still.any() else 0.0
    return ua, _cos(d[:e], u[:e]), (_amp(d[:e]) / ua if ua > 0 else float("nan")), sm


def measure_bundle(bundle: Bundle, data: UnitData, *, t: float = 1.0, sigma: float = SIGMA,
                   identity_factors: tuple[str, ...] = ("identity",)) -> BundleFidelity:
    """Every preset's amplitude and, where the corpus defines its name, cosine, ratio and still motion
    against the data; the happiness mouth-corner lift; every expression slider's reach at +-sigma."""
    e = data.eval_vertices
    ref, ref_desc = reference_codes(bundle)
    presets = _expression_presets(bundle, identity_factors)
    x = bundle.decode(_batch([ref] + [_preset_codes(bundle, ref, p, t) for p in presets])).astype(np.float64)
    disp = x[1:] - x[0]
    fields = data_fields(data.names, data.units)
    rows = []
    for p, d in zip(presets, disp):
        r = PresetFidelity(p.name, p.group, p.factor, _amp(d[:e]))
        if p.name in fields:
            r.data_amplitude_mm, r.cosine, r.amplitude_ratio, r.still_motion_mm = _compare(d, t * fields[p.name], e)
        rows.append(r)
    lift = None
    if any(p.name == "happiness" for p in presets) and all(s in data.names for s in SMILE):
        cv = _corners(data)
        d = disp[[p.name for p in presets].index("happiness")]
        smile = sum(data.units[data.names.index(s)] for s in SMILE)
        lift = CornerLift(cv, float(d[cv, 1].mean()), float(smile[cv, 1].mean()))
    mean = {f.name: f.mean for f in bundle.factors}
    srows, keys = [mean], []
    for f in bundle.factors:
        if f.name in identity_factors:
            continue
        for j in range(len(f.mean)):
            for sgn in (1.0, -1.0):
                c = dict(mean)
                c[f.name] = f.mean.copy()
                c[f.name][j] += sgn * sigma * f.std[j]
                srows.append(c)
            keys.append((f, j))
    y = bundle.decode(_batch(srows)).astype(np.float64)
    sliders = []
    for i, (f, j) in enumerate(keys):
        nm = f.component_names[j] if j < len(f.component_names) else ""
        da = _amp(data.units[data.names.index(nm), :e]) if nm in data.names else None
        sliders.append(SliderReach(f.name, j, _amp(y[1 + 2 * i, :e] - y[0, :e]), _amp(y[2 + 2 * i, :e] - y[0, :e]), nm, da))
    cmp_rows = [r for r in rows if r.cosine is not None]
    named = [s for s in sliders if s.data_amplitude_mm]
    summary = {
        "compared_presets": len(cmp_rows),
        "arkit_presets": sum(r.group == "arkit" for r in cmp_rows),
        "cosine_min": _pct([r.cosine for r in cmp_rows], 0), "cosine_median": _pct([r.cosine for r in cmp_rows], 50),
        "ratio_min": _pct([r.amplitude_ratio for r in cmp_rows], 0),
        "ratio_median": _pct([r.amplitude_ratio for r in cmp_rows], 50),
        "ratio_max": _pct([r.amplitude_ratio for r in cmp_rows], 100),
        "still_motion_max_mm": _pct([r.still_motion_mm for r in cmp_rows], 100),
        "by_group": {g: {"presets": sum(r.group == g for r in cmp_rows),
                         "cosine_min": _pct([r.cosine for r in cmp_rows if r.group == g], 0),
                         "ratio_min": _pct([r.amplitude_ratio for r in cmp_rows if r.group == g], 0),
                         "ratio_max": _pct([r.amplitude_ratio for r in cmp_rows if r.group == g], 100)}
                     for g in dict.fromkeys(r.group for r in cmp_rows)},
        "slider_reach_median_mm": _pct([s.amplitude_mm for s in sliders], 50),
        "slider_reach_max_mm": _pct([s.amplitude_mm for s in sliders], 100),
        "slider_reach_median_mm_by_factor": {k: _pct([s.amplitude_mm for s in sliders if s.factor == k], 50)
                                             for k in dict.fromkeys(s.factor for s in sliders)},
        "named_slider_ratio_min": _pct([s.amplitude_mm / s.data_amplitude_mm for s in named], 0),
        "named_slider_ratio_median": _pct([s.amplitude_mm / s.data_amplitude_mm for s in named], 50),
        "preset_amplitude_median_mm": _pct([r.amplitude_mm for r in rows], 50),
        "intensity": t, "sigma": sigma,
    }
    return BundleFidelity(bundle=bundle.name, reference=ref_desc, presets=rows, corner_lift=lift,
                          sliders=sliders, summary=summary)


def identity_sweep(bundle: Bundle, identities: np.ndarray, fields_per_identity: list[dict[str, np.ndarray]], *,
                   eval_vertices: int, source: str, population: str, reference: str,
                   identity_factors: tuple[str, ...] = ("identity",)) -> IdentitySweep:
    """Every preset with a data field on each identity code (M, d_id), against that identity's data
    fields (one dict per identity, or one dict shared by all)."""
    presets = [p for p in _expression_presets(bundle, identity_factors) if p.name in fields_per_identity[0]]
    worst, ratios, cosines, stills, top = [], [], [], [], []
    for m, code in enumerate(np.asarray(identities, np.float64)):
        ref, _ = reference_codes(bundle, identity=code)
        x = bundle.decode(_batch([ref] + [_preset_codes(bundle, ref, p, 1.0) for p in presets])).astype(np.float64)
        f = fields_per_identity[m if len(fields_per_identity) > 1 else 0]
        rs = []
        for p, d in zip(presets, x[1:] - x[0]):
            _, c, r, sm = _compare(d, f[p.name], eval_vertices)
            rs.append(r)
            cosines.append(c)
            stills.append(sm)
            top.append({"identity": m, "preset": p.name, "ratio": r, "still_motion_mm": sm})
        ratios += rs
        worst.append(max(rs) if rs else float("nan"))
    top.sort(key=lambda t: -t["ratio"])
    return IdentitySweep(source=source, population=population, reference=reference, identities=len(identities),
                         presets=len(presets),
                         worst_ratio_median=_pct(worst, 50), worst_ratio_max=_pct(worst, 100), ratio_min=_pct(ratios, 0),
                         cosine_min=_pct(cosines, 0), cosine_median=_pct(cosines, 50),
                         still_motion_max_mm=_pct(stills, 100), still_motion_median_mm=_pct(stills, 50), worst=top[:5])


def prior_identities(bundle: Bundle, count: int, *, seed: int = 0) -> np.ndarray:
    f = bundle.factor("identity")
    return f.mean + np.random.default_rng(seed).standard_normal((count, len(f.mean))) * f.std


def fit_identity_codes(bundle: Bundle, neutrals: np.ndarray, *, tol_mm: float = 1e-2) -> np.ndarray | None:
    """Identity codes (M, d_id) whose neutral face is closest (least squares, all vertices) to
    ``neutrals`` (M, n, 3), for a bundle whose neutral face is affine in the identity code (checked:
    None when it is not, e.g. the GAN)."""
    f = bundle.factor("identity")
    d = len(f.mean)
    ref, _ = reference_codes(bundle)
    rows = [ref]
    for j in range(d):
        c = dict(ref)
        c["identity"] = f.mean.copy()
        c["identity"][j] += f.std[j]
        rows.append(c)
    rng = np.random.default_rng(5)
    probe = f.mean + rng.standard_normal(d) * f.std
    c = dict(ref)
    c["identity"] = probe
    rows.append(c)
    x = bundle.decode(_batch(rows)).astype(np.float64).reshape(len(rows), -1)
    base, jac = x[0], (x[1:1 + d] - x[0]).T / f.std          # (3n,), (3n, d)
    if np.abs(base + jac @ (probe - f.mean) - x[-1]).max() > tol_mm:
        return None
    y = np.asarray(neutrals, np.float64).reshape(len(neutrals), -1) - base
    return f.mean + np.linalg.lstsq(jac, y.T, rcond=None)[0].T


def held_out_fit(bundle: Bundle, data: UnitData) -> dict | None:
    """``evaluation.held_out_fit`` on the bundle's native tensors (None without them)."""
    from ..bundles.native import read_native
    from ..mae.eval_models import MultilinearEval
    from .held_out_fit import fit_held_out, plain_ict_faces

    nat = read_native(bundle.path) if bundle.path is not None else None
    if nat is None or data.held_out is None or not nat.constant_terms:
        return None
    model = MultilinearEval(bundle.name, nat.mean, nat.basis, nat.core, region_vertices=data.eval_vertices,
                            constant_terms=True)
    r = fit_held_out(model, plain_ict_faces(data.held_out))
    return asdict(r)


def neutral_faces(bundle: Bundle, identities: np.ndarray) -> np.ndarray:
    """(M, n, 3) the reference (neutral) face of each identity code."""
    rows = [reference_codes(bundle, identity=c)[0] for c in np.asarray(identities, np.float64)]
    return bundle.decode(_batch(rows)).astype(np.float64)


def sweeps(bundle: Bundle, data: UnitData, *, prior_count: int) -> list[IdentitySweep]:
    """Presets on identities from the prior (against the generic ICT units and against each face's own
    transferred units) and on held-out corpus identities (against their own units)."""
    from ..corpus.rigs import rigs_for_neutrals

    e = data.eval_vertices
    prior = prior_identities(bundle, prior_count)
    out = [identity_sweep(bundle, prior, [data_fields(data.names, data.units)], eval_vertices=e,
                          source=f"{prior_count} identities from the prior, against the generic ICT units",
                          population="prior", reference="generic")]
    if data.corpus is not None:
        rigs, resid = rigs_for_neutrals(data.corpus, neutral_faces(bundle, prior))
        sw = identity_sweep(bundle, prior, [data_fields(data.names, u) for u in rigs.units], eval_vertices=e,
                            source=f"{prior_count} identities from the prior, against each face's own ICT units"
                                   " (ICT identity fitted to its neutral, units transferred)",
                            population="prior", reference="own")
        sw.ict_fit_residual_max_mm = float(resid.max())
        out.append(sw)
    if data.held_out is not None:
        codes = fit_identity_codes(bundle, data.held_out.neutral)
        if codes is not None:
            fields = [data_fields(data.names, u) for u in data.held_out.units]
            out.append(identity_sweep(bundle, codes, fields, eval_vertices=e,
                                      source=f"{data.held_out_source}, against their own transferred units",
                                      population="held-out", reference="own"))
    return out


def goals(r: BundleFidelity) -> dict[str, bool | None]:
    """Issue 24's goals on one bundle's result (None: not measurable for this bundle)."""
    s = r.summary
    out: dict[str, bool | None] = {
        "presets_cosine": None if s["compared_presets"] == 0 else s["cosine_min"] >= COSINE_MIN,
        "presets_ratio": None if s["compared_presets"] == 0 else RATIO_RANGE[0] <= s["ratio_min"] and s["ratio_max"] <= RATIO_RANGE[1],
        "happiness_corners": None if r.corner_lift is None else r.corner_lift.model_mm >= CORNER_LIFT_MIN_MM,
    }
    for sw in r.sweeps:
        if sw.reference != "own":
            continue
        key = sw.population.replace("-", "_")
        out[f"{key}_ratio"] = None if sw.presets == 0 else sw.worst_ratio_max <= PRIOR_RATIO_MAX
        out[f"{key}_still"] = None if sw.presets == 0 else sw.still_motion_max_mm < STILL_MOTION_MAX_MM
    if r.fit is not None:
        out["fit"] = r.fit["median_mm"] <= FIT_MAX_MM
    return out


# ---------------------------------------------------------------- report

def _f(v, nd: int = 2) -> str:
    return "–" if v is None else f"{v:.{nd}f}"


def _ok(v: bool | None) -> str:
    return "–" if v is None else ("yes" if v else "**no**")


def headline_rows(results: list[BundleFidelity]) -> list[str]:
    L = ["| bundle | happiness corners (mm) | presets compared | cosine min / median | ratio min–max | "
         "prior identities vs generic units: worst ratio median / max, still motion max (mm) | prior identities vs "
         "their own units: same | held-out identities vs their own units: same | "
         "held-out plain-ICT fit, median (mm) | slider ±3σ median (mm) |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        s, c = r.summary, r.corner_lift
        sw = {f"{x.population}/{x.reference}": x for x in r.sweeps}

        def swc(k):
            x = sw.get(k)
            if x is None or x.presets == 0:
                return "–"
            return f"{_f(x.worst_ratio_median)} / {_f(x.worst_ratio_max)}, {_f(x.still_motion_max_mm)}"
        L.append(f"| {r.bundle} | {_f(c.model_mm if c else None)} | {s['compared_presets']} | "
                 f"{_f(s['cosine_min'], 3)} / {_f(s['cosine_median'], 3)} | {_f(s['ratio_min'])}–{_f(s['ratio_max'])} | "
                 f"{swc('prior/generic')} | {swc('prior/own')} | {swc('held-out/own')} | "
                 f"{_f(r.fit['median_mm'], 3) if r.fit else '–'} | "
                 f"{_f(s['slider_reach_median_mm'])} |")
    return L


def card_section(r: BundleFidelity, *, report: str) -> str:
    """The model card's section for one bundle (between CARD_BEGIN / CARD_END)."""
    g = goals(r)
    return "\n".join([CARD_BEGIN, "## Presets and sliders against the ICT data", "",
                      f"Measured by `python -m mien_training.evaluation.preset_fidelity` ({report}; definitions there):", "",
                      *headline_rows([r]), "",
                      "Goals (issue 24): " + "; ".join(f"{k} {_ok(v)}" for k, v in g.items()) + ".", CARD_END, ""])


def render_markdown(results: list[BundleFidelity], ref: DataReference, *, command: str, check: dict | None,
                    runtime_s: float) -> str:
    L = ["# Preset fidelity: how far the shipped presets and sliders move the face, against the ICT data", "",
         f"`{command}` ({runtime_s:.0f} s). Module: `mien_training.evaluation.preset_fidelity` (definitions in its "
         "docstring). Decoded with ONNX Runtime on `decoder.onnx`, with the manifest's priors and presets; cosine and "
         "amplitude over the evaluation region (narrow face), still motion over the whole template. Data = the ICT "
         "Face Model's shapes (corpus frame) under each preset's corpus meaning.", ""]
    if check is not None:
        L += [f"Units check (corpus units vs ICT's raw shapes): names match ICT: {check.get('names_match_ict')}; "
              f"best rotation {_f(check.get('rotation_deg'), 3)}°, residual after it ≤ {_f(check.get('max_residual_mm'), 4)} mm; "
              f"template.obj vs the corpus template ≤ {_f(check.get('bundle_template_max_diff_mm'), 6)} mm.", ""]
    L += ["## Headline", "", *headline_rows(results), "",
          f"Goals (issue 24): cosine ≥ {COSINE_MIN}, ratio {RATIO_RANGE[0]}–{RATIO_RANGE[1]} (at the prior-mean identity); "
          f"happiness corners ≥ +{CORNER_LIFT_MIN_MM} mm; on prior and held-out identities every preset ≤ {PRIOR_RATIO_MAX}× "
          f"that face's own data field and the vertices it leaves still (< {STILL_MM} mm) move < {STILL_MOTION_MAX_MM} mm "
          "(the comparison with the generic ICT units is reported beside it: a face's own units differ from them); "
          f"held-out fit ≤ {FIT_MAX_MM} mm and ≤ the additive ict-linear.", "",
          "| bundle | " + " | ".join(goals(results[0]).keys()) + " |" if results else "",
          "|---|" + "---|" * (len(goals(results[0])) if results else 0)]
    for r in results:
        g = goals(r)
        L.append(f"| {r.bundle} | " + " | ".join(_ok(g.get(k)) for k in goals(results[0])) + " |")
    L += ["", f"Data scale: a full smile (mouthSmile_L + mouthSmile_R) moves {ref.full_smile_mm:.1f} mm, "
          f"jawOpen {ref.jaw_open_mm:.1f} mm (largest vertex displacement).", ""]
    for r in results:
        L += [f"## {r.bundle}: presets at intensity {r.summary['intensity']:g} ({r.reference})", "",
              "| preset | group | amplitude (mm) | data (mm) | ratio | cosine | still motion (mm) |",
              "|---|---|---|---|---|---|---|"]
        for p in r.presets:
            L.append(f"| {p.name} | {p.group} | {_f(p.amplitude_mm)} | {_f(p.data_amplitude_mm)} | "
                     f"{_f(p.amplitude_ratio)} | {_f(p.cosine, 3)} | {_f(p.still_motion_mm)} |")
        if r.corner_lift:
            c = r.corner_lift
            L += ["", f"Mouth corners (vertices {c.vertices}): happiness lifts them {c.model_mm:+.2f} mm, "
                  f"the data (mouthSmile_L + _R) {c.data_mm:+.2f} mm."]
        for sw in r.sweeps:
            L += ["", f"Identities ({sw.source}): {sw.identities} identities × {sw.presets} presets; worst preset per "
                  f"identity: ratio median {_f(sw.worst_ratio_median)}, max {_f(sw.worst_ratio_max)}; smallest ratio "
                  f"{_f(sw.ratio_min)}; cosine min {_f(sw.cosine_min, 3)} (median {_f(sw.cosine_median, 3)}); still motion "
                  f"max {_f(sw.still_motion_max_mm)} mm (median {_f(sw.still_motion_median_mm)} mm). Largest ratios: "
                  + ", ".join(f"{w['preset']} {_f(w['ratio'])}" for w in sw.worst) + "."
                  + (f" ICT fit of the faces: largest residual {_f(sw.ict_fit_residual_max_mm, 3)} mm."
                     if sw.ict_fit_residual_max_mm is not None else "")]
        if r.fit:
            L += ["", f"Fit to held-out plain-ICT faces ({r.fit['faces']} faces): median {r.fit['median_mm']:.4f} mm, "
                  f"mean {r.fit['mean_mm']:.4f} mm, 90th percentile {r.fit['p90_mm']:.4f} mm."]
        L += ["", f"### {r.bundle}: sliders at ±{r.summary['sigma']:g}σ (largest displacement, mm)", "",
              "| factor | dim | name | +3σ | −3σ | data (unit at weight 1) |", "|---|---|---|---|---|---|"]
        for s in r.sliders:
            L.append(f"| {s.factor} | {s.dim} | {s.name} | {_f(s.amplitude_mm, 1)} | {_f(s.minus_amplitude_mm, 1)} | "
                     f"{_f(s.data_amplitude_mm, 1)} |")
        L.append("")
    return "\n".join(L) + "\n"


def measure(bundle_dir: Path, data: UnitData, *, t: float = 1.0, prior_count: int = 100) -> BundleFidelity:
    b = load_bundle(bundle_dir)
    r = measure_bundle(b, data, t=t)
    r.sweeps = sweeps(b, data, prior_count=prior_count)
    r.fit = held_out_fit(b, data)
    return r


def main(argv: Sequence[str] | None = None) -> int:
    from ..report_files import TRAINING_ROOT, cli_command, shown_path, update_card_section, write_markdown_and_json

    default_out = TRAINING_ROOT / "reports" / "preset_fidelity.md"
    ap = argparse.ArgumentParser(prog="python -m mien_training.evaluation.preset_fidelity", description=__doc__.split("\n")[0])
    ap.add_argument("--bundle", type=Path, action="append", required=True, help="a bundle folder (repeatable)")
    ap.add_argument("--out", type=Path, default=default_out)
    ap.add_argument("--intensity", type=float, default=1.0)
    ap.add_argument("--prior-identities", type=int, default=100)
    ap.add_argument("--small", action="store_true", help="units and held-out identities of the small test corpus")
    ap.add_argument("--cards", action="store_true", help="also write the section into each bundle's MODEL_CARD.md")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    data = load_unit_data(small=a.small)
    try:
        check = units_check(data, bundle=a.bundle[0], template=data.template)
    except Exception as exc:  # the ICT shapes absent: the report says so
        check = {"error": str(exc)}
    results = [measure(b, data, t=a.intensity, prior_count=a.prior_identities) for b in a.bundle]
    ref = data_reference(data)
    runtime = time.perf_counter() - t0
    cmd = cli_command("mien_training.evaluation.preset_fidelity", runs=a.bundle, out=a.out, default_out=default_out,
                      flag="--bundle")
    if a.cards:
        cmd += " --cards"
    md = render_markdown(results, ref, command=cmd, check=check, runtime_s=runtime)
    write_markdown_and_json(a.out, markdown=md, data={"command": cmd, "runtime_s": runtime, "units_check": check,
                                                      "data_reference": asdict(ref), "held_out": data.held_out_source,
                                                      "bundles": [{**asdict(r), "goals": goals(r)} for r in results]})
    if a.cards:
        for b, r in zip(a.bundle, results):
            card = Path(b) / "MODEL_CARD.md"
            if card.exists():
                update_card_section(card, card_section(r, report=shown_path(a.out)), begin=CARD_BEGIN, end=CARD_END)
    print(f"wrote {shown_path(a.out)} ({runtime:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
