"""How far a shipped bundle's presets (and sliders) move the face, against the ICT data they name.

Objective: measurement only. For a mien bundle (``assets/models/ict-mae``, ``assets/models/ict-gan``)
decoded as shipped (``decoder.onnx`` through ONNX Runtime, CPU, one thread), with the manifest's
factor priors and presets, measure each preset's displacement field and compare it with the ICT
Face Model's own ARKit unit shapes (the corpus' ``arkit_units``), so that a later change can be
judged against the data rather than against itself.

Definitions (as the editor applies a preset):

* Identity: every factor not being varied sits at its prior mean (the manifest's ``prior.mean``).
* Reference face: the prior mean for every factor, except that when the bundle has a preset named
  ``neutral`` (group ``emotion``), its factor is set to that code (both shipped bundles have one;
  the report states which reference was used).
* Preset at intensity t: the reference codes with the preset's factor set to
  ``mean + t (code - mean)``; displacement d(t) = face(preset at t) - face(reference), (n, 3) mm.
  Factors other than the preset's stay at the reference (for the GAN's viseme presets the
  expression factor stays at the neutral code).
* Data counterpart of an ARKit preset (group ``arkit``): the ICT unit at weight 1 as the corpus and
  the exporter use it (``corpus.expressions.arkit_unit_weights``: mouthClose also activates
  jawOpen), in the corpus frame, (n, 3) mm.
* Cosine: between the two displacement fields flattened over the evaluation region (vertices
  0..eval_vertices-1, the narrow face area), 1 = same direction field.
* Amplitude: the largest vertex displacement norm over the evaluation region (mm); amplitude ratio =
  the preset's ÷ the unit's (1 = as far as the data).
* Mouth-corner lift (preset ``happiness``): mean +y (up, the corpus frame's vertical) displacement
  of the two mouth-corner vertices, against ICT mouthSmile_L + mouthSmile_R at weight 1. The
  corners are the vertex each smile unit moves most (one per side), within the evaluation region.
  Positive = corners go up.
* Slider reach: every dimension of every non-identity factor set to prior mean + 3 prior std (all
  else at the prior mean); its amplitude against the prior-mean face. The data's reference scale:
  the amplitudes of mouthSmile_L + mouthSmile_R (a full smile) and of jawOpen.

Shapes/units: faces (B, n, 3) float32 mm, n = 9409 template vertices; codes (B, dim) per factor.
Emotion / viseme presets have no single ICT unit: only their amplitude is reported.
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
           "DataReference", "BundleFidelity", "load_bundle", "load_unit_data", "units_check",
           "reference_codes", "preset_displacement", "measure_bundle", "data_reference", "render_markdown", "main"]

SIGMA = 3.0
SMILE = ("mouthSmile_L", "mouthSmile_R")


@dataclass(frozen=True)
class Factor:
    name: str
    mean: np.ndarray   # (dim,)
    std: np.ndarray    # (dim,)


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

    def factor(self, name: str) -> Factor:
        return next(f for f in self.factors if f.name == name)


@dataclass
class UnitData:
    names: list[str]
    units: np.ndarray          # (53, n, 3) mm, ICT ARKit unit deltas at weight 1 (corpus frame)
    eval_vertices: int         # evaluation region = vertices 0..eval_vertices-1
    template: np.ndarray | None = None   # (n, 3) mm, the corpus template (generic neutral)


@dataclass
class PresetFidelity:
    name: str
    group: str
    factor: str
    amplitude_mm: float
    data_amplitude_mm: float | None = None
    cosine: float | None = None
    amplitude_ratio: float | None = None


@dataclass
class CornerLift:
    vertices: list[int]
    model_mm: float
    data_mm: float


@dataclass
class SliderReach:
    factor: str
    dim: int
    amplitude_mm: float


@dataclass
class DataReference:
    full_smile_mm: float       # amplitude of mouthSmile_L + mouthSmile_R
    jaw_open_mm: float


@dataclass
class BundleFidelity:
    bundle: str
    reference: str
    presets: list[PresetFidelity]
    corner_lift: CornerLift | None
    sliders: list[SliderReach]
    summary: dict = field(default_factory=dict)


# ---------------------------------------------------------------- loading

def load_bundle(path: Path, *, threads: int = 1) -> Bundle:
    """A bundle's ``decoder.onnx`` (ONNX Runtime) with the manifest's factors and presets."""
    from ..bundles.ort import ort_session

    path = Path(path)
    man = json.loads((path / "manifest.json").read_text())
    session = ort_session(path / "decoder.onnx", threads=threads)
    inputs = [i.name for i in session.get_inputs()]
    factors = [Factor(f["name"], np.asarray(f["prior"]["mean"], np.float64), np.asarray(f["prior"]["std"], np.float64))
               for f in man["factors"]]
    presets = [Preset(p["name"], p.get("group", ""), p["factor"], np.asarray(p["code"], np.float64))
               for p in man.get("presets", [])]

    def decode(codes: dict[str, np.ndarray]) -> np.ndarray:
        b = len(next(iter(codes.values())))
        out = []
        for s in range(0, b, 64):
            feed = {k: np.asarray(codes[k][s:s + 64], np.float32) for k in inputs}
            out.append(np.asarray(session.run(None, feed)[0], np.float32))
        return np.concatenate(out)

    return Bundle(name=man.get("id", path.name), factors=factors, presets=presets, decode=decode)


def load_unit_data() -> UnitData:
    """The corpus' ICT ARKit units (small test corpus: the same ICT shapes, see :func:`units_check`)."""
    from ..mae.corpus_adapter import load_mae_data

    d = load_mae_data(small=True)
    return UnitData(names=list(d.arkit_names), units=np.asarray(d.arkit_units, np.float64), eval_vertices=int(d.eval_vertices),
                    template=np.asarray(d.template_vertices, np.float64))


def units_check(data: UnitData, ict_path: Path | None = None, *, bundle: Path | None = None,
                template: np.ndarray | None = None) -> dict:
    """The corpus units against ICT's raw expression shapes: the best rotation between them (the
    corpus frame's gauge: the corpus' mean GPA rotation, which can differ by a fraction of a degree
    between the small corpus and the full one the bundles were trained on) and the residual after it.
    Amplitudes are rotation-invariant; a gauge difference of theta changes a cosine by at most
    about theta (radians). With ``bundle`` and ``template`` (the corpus template, (n, 3) mm): the
    largest distance between the bundle's template.obj and it (same frame: ~0)."""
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


def reference_codes(bundle: Bundle) -> tuple[dict[str, np.ndarray], str]:
    """(codes (dim,) per factor, description) of the reference face."""
    codes = {f.name: f.mean.copy() for f in bundle.factors}
    neutral = next((p for p in bundle.presets if p.name == "neutral"), None)
    if neutral is None:
        return codes, "prior mean (no neutral preset)"
    codes[neutral.factor] = neutral.code.copy()
    return codes, f"neutral preset ({neutral.factor} factor), other factors at the prior mean"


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


def _data_fields(data: UnitData) -> dict[str, np.ndarray]:
    from ..corpus.expressions import arkit_unit_weights

    w = arkit_unit_weights(data.names, intensity=1.0)
    return {nm: np.einsum("k,kvc->vc", w[j], data.units) for j, nm in enumerate(data.names)}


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


def measure_bundle(bundle: Bundle, data: UnitData, *, t: float = 1.0, sigma: float = SIGMA,
                   identity_factors: tuple[str, ...] = ("identity",)) -> BundleFidelity:
    """Every preset's amplitude (and, for ARKit presets, cosine and ratio to its ICT unit), the
    happiness mouth-corner lift, and every expression slider's reach at +sigma."""
    e = data.eval_vertices
    ref, ref_desc = reference_codes(bundle)
    presets = [p for p in bundle.presets if p.name != "neutral" and p.factor not in identity_factors]
    x = bundle.decode(_batch([ref] + [_preset_codes(bundle, ref, p, t) for p in presets])).astype(np.float64)
    disp = x[1:, :e] - x[0, :e]
    fields = _data_fields(data)
    rows = []
    for p, d in zip(presets, disp):
        r = PresetFidelity(p.name, p.group, p.factor, _amp(d))
        if p.group == "arkit" and p.name in fields:
            u = fields[p.name][:e]
            r.data_amplitude_mm, r.cosine = _amp(u), _cos(d, u)
            r.amplitude_ratio = r.amplitude_mm / r.data_amplitude_mm if r.data_amplitude_mm > 0 else float("nan")
        rows.append(r)
    lift = None
    if any(p.name == "happiness" for p in presets) and all(s in data.names for s in SMILE):
        cv = _corners(data)
        d = disp[[p.name for p in presets].index("happiness")]
        smile = sum(data.units[data.names.index(s)] for s in SMILE)
        lift = CornerLift(cv, float(d[cv, 1].mean()), float(smile[cv, 1].mean()))
    # sliders: +sigma std per dimension of each non-identity factor, against the prior-mean face
    mean = {f.name: f.mean for f in bundle.factors}
    srows, keys = [mean], []
    for f in bundle.factors:
        if f.name in identity_factors:
            continue
        for j in range(len(f.mean)):
            c = dict(mean)
            c[f.name] = f.mean.copy()
            c[f.name][j] += sigma * f.std[j]
            srows.append(c)
            keys.append((f.name, j))
    y = bundle.decode(_batch(srows)).astype(np.float64)
    sliders = [SliderReach(k, j, _amp(y[i + 1, :e] - y[0, :e])) for i, (k, j) in enumerate(keys)]
    ark = [r for r in rows if r.cosine is not None]
    summary = {
        "arkit_presets": len(ark),
        "arkit_cosine_median": _pct([r.cosine for r in ark], 50), "arkit_cosine_p10": _pct([r.cosine for r in ark], 10),
        "arkit_ratio_median": _pct([r.amplitude_ratio for r in ark], 50),
        "arkit_ratio_p10": _pct([r.amplitude_ratio for r in ark], 10),
        "arkit_ratio_p90": _pct([r.amplitude_ratio for r in ark], 90),
        "slider_reach_median_mm": _pct([s.amplitude_mm for s in sliders], 50),
        "slider_reach_max_mm": _pct([s.amplitude_mm for s in sliders], 100),
        "slider_reach_median_mm_by_factor": {k: _pct([s.amplitude_mm for s in sliders if s.factor == k], 50)
                                             for k in dict.fromkeys(s.factor for s in sliders)},
        "preset_amplitude_median_mm": _pct([r.amplitude_mm for r in rows], 50),
        "intensity": t, "sigma": sigma,
    }
    return BundleFidelity(bundle=bundle.name, reference=ref_desc, presets=rows, corner_lift=lift,
                          sliders=sliders, summary=summary)


# ---------------------------------------------------------------- report

def _f(v, nd: int = 2) -> str:
    return "–" if v is None else f"{v:.{nd}f}"


def render_markdown(results: list[BundleFidelity], ref: DataReference, *, command: str, check: dict | None,
                    runtime_s: float) -> str:
    L = ["# Preset fidelity: how far the shipped presets move the face, against the ICT data", "",
         f"`{command}` ({runtime_s:.0f} s). Module: `mien_training.evaluation.preset_fidelity` (definitions in its "
         "docstring). Decoded with ONNX Runtime on `decoder.onnx`, the manifest's priors and presets, at the "
         "prior-mean identity, over the evaluation region (narrow face); data = the ICT Face Model's ARKit unit "
         "shapes at weight 1 (corpus frame). Displacements in mm; cosine over the flattened field.", ""]
    if check is not None:
        a_b = results[0].bundle if results else "the bundle"
        L += [f"Units check (corpus units vs ICT's raw shapes): names match ICT: {check.get('names_match_ict')}; "
              f"best rotation {_f(check.get('rotation_deg'), 3)}°, residual after it ≤ {_f(check.get('max_residual_mm'), 4)} mm, "
              f"largest-norm ratio {_f(check.get('max_norm_ratio'), 4)} (the corpus frame's gauge only); "
              f"{a_b}'s template.obj vs the corpus template: ≤ {_f(check.get('bundle_template_max_diff_mm'), 6)} mm. "
              "Amplitudes are exact; a gauge difference of θ between this corpus and the bundles' moves a cosine by ≤ ~θ (rad).", ""]
    L += ["## Headline", "",
          "| bundle | reference | happiness corner lift (mm) | data (mm) | ARKit cosine median / p10 | "
          "ARKit amplitude ratio median (p10–p90) | slider +3σ median / max (mm) |",
          "|---|---|---|---|---|---|---|"]
    for r in results:
        s, c = r.summary, r.corner_lift
        ark = (f"{_f(s['arkit_cosine_median'])} / {_f(s['arkit_cosine_p10'])}" if s["arkit_presets"] else "– (no ARKit presets)")
        rat = (f"{_f(s['arkit_ratio_median'])} ({_f(s['arkit_ratio_p10'])}–{_f(s['arkit_ratio_p90'])})" if s["arkit_presets"] else "–")
        L.append(f"| {r.bundle} | {r.reference} | {_f(c.model_mm if c else None)} | {_f(c.data_mm if c else None)} | "
                 f"{ark} | {rat} | {_f(s['slider_reach_median_mm'])} / {_f(s['slider_reach_max_mm'])} |")
    L += ["", "Slider +3σ median by factor (mm): " + "; ".join(
        f"{r.bundle} " + ", ".join(f"{k} {_f(v)}" for k, v in r.summary["slider_reach_median_mm_by_factor"].items())
        for r in results) + "."]
    L += ["", f"Data scale: a full smile (mouthSmile_L + mouthSmile_R) moves {ref.full_smile_mm:.1f} mm, "
          f"jawOpen {ref.jaw_open_mm:.1f} mm (largest vertex displacement).", ""]
    for r in results:
        L += [f"## {r.bundle}: presets at intensity {r.summary['intensity']:g}", "",
              "| preset | group | factor | amplitude (mm) | data (mm) | ratio | cosine |", "|---|---|---|---|---|---|---|"]
        for p in r.presets:
            L.append(f"| {p.name} | {p.group} | {p.factor} | {_f(p.amplitude_mm)} | {_f(p.data_amplitude_mm)} | "
                     f"{_f(p.amplitude_ratio)} | {_f(p.cosine)} |")
        if r.corner_lift:
            c = r.corner_lift
            L += ["", f"Mouth corners (vertices {c.vertices}): happiness lifts them {c.model_mm:+.2f} mm, "
                  f"the data (mouthSmile_L + _R) {c.data_mm:+.2f} mm."]
        L += ["", f"### {r.bundle}: sliders at +{r.summary['sigma']:g}σ (largest displacement, mm)", "",
              "| factor | " + " | ".join(str(j) for j in range(max(s.dim for s in r.sliders) + 1)) + " |",
              "|---|" + "---|" * (max(s.dim for s in r.sliders) + 1)]
        for fac in dict.fromkeys(s.factor for s in r.sliders):
            vals = {s.dim: s.amplitude_mm for s in r.sliders if s.factor == fac}
            L.append(f"| {fac} | " + " | ".join(_f(vals.get(j), 1) if j in vals else "" for j in
                                               range(max(s.dim for s in r.sliders) + 1)) + " |")
        L.append("")
    return "\n".join(L) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    from ..report_files import TRAINING_ROOT, cli_command, shown_path, write_markdown_and_json

    default_out = TRAINING_ROOT / "reports" / "preset_fidelity.md"
    ap = argparse.ArgumentParser(prog="python -m mien_training.evaluation.preset_fidelity", description=__doc__.split("\n")[0])
    ap.add_argument("--bundle", type=Path, action="append", required=True, help="a bundle folder (repeatable)")
    ap.add_argument("--out", type=Path, default=default_out)
    ap.add_argument("--intensity", type=float, default=1.0)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    data = load_unit_data()
    try:
        check = units_check(data, bundle=a.bundle[0], template=data.template)
    except Exception as exc:  # the ICT shapes absent: the report says so
        check = {"error": str(exc)}
    results = [measure_bundle(load_bundle(b), data, t=a.intensity) for b in a.bundle]
    ref = data_reference(data)
    runtime = time.perf_counter() - t0
    cmd = cli_command("mien_training.evaluation.preset_fidelity", runs=a.bundle, out=a.out, default_out=default_out, flag="--bundle")
    md = render_markdown(results, ref, command=cmd, check=check, runtime_s=runtime)
    write_markdown_and_json(a.out, markdown=md, data={"command": cmd, "runtime_s": runtime, "units_check": check,
                                                      "data_reference": asdict(ref),
                                                      "bundles": [asdict(r) for r in results]})
    print(f"wrote {shown_path(a.out)} ({runtime:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
