"""How much a ``gan.evaluate`` table moves with its sampling seed: one bundle's row over several seeds.

    python -m mien_training.gan.seed_spread_report --eval reports/A.json --eval reports/B.json ...
        [--gan-bundle ../assets/models/ict-gan] [--out reports/gan_seed_spread.md]
        [--card ../assets/models/ict-gan/MODEL_CARD.md]

Every number of ``gan.evaluate`` is measured on sampled sets (anchors and pairs of the decoupling
test, diversity pairs, specificity samples, landmark targets) drawn from ``--seed``. One run's
Dec-Id comes from 100 anchor codes with 10 pairs each, so a single run cannot say whether a goal
such as "identity decoupling >= 98%" holds or was drawn. This report reads several evaluation
JSONs of the same protocol at different seeds and gives, per model and metric, the mean, the
sample standard deviation over seeds, the range and the per-seed values; and for the bundle
``--gan-bundle`` (found in every report by the sha256 of its ``decoder.onnx``) the goals of the
issue checked on the mean *and* at every seed, with its paired difference to the MAE (same seed,
same sampled targets where the protocol shares them), and its paired differences to every other row
measured at two or more of the same seeds.

The reports must agree on everything but the seed (``SeedSpreadError`` otherwise): the corpus, the
evaluation sizes, the embedding nets' thresholds (the same judges) and the seeds must all differ.
Rows are matched by the decoder's sha256 for GAN bundles (a row's display name may differ between
reports) and by name for the other models; a row is reported when it is in at least two reports.
Reads the reports' JSON only (loads no model, measures nothing): seconds. ``--card`` writes the bundle's summary into its model card as
the "Measured across evaluation seeds" section (replaced in place on a rerun).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from ..evaluation.goals import diversity_ratio_met, expression_margin_met, identity_decoupling_met, specificity_met
from ..report_files import TRAINING_ROOT, shown_path, update_card_section, write_markdown_and_json

__all__ = ["SeedSpreadError", "Metric", "METRICS", "PAIRED_METRICS", "seed_spread", "render", "card_section", "main"]

CARD_BEGIN = "<!-- seed_spread_report: begin -->"
CARD_END = "<!-- seed_spread_report: end -->"
DEFAULT_BUNDLE = TRAINING_ROOT.parent / "assets" / "models" / "ict-gan"
DEFAULT_OUT = TRAINING_ROOT / "reports" / "gan_seed_spread.md"
TAU_TOLERANCE = 1e-6      # thresholds of the same cached embedding nets are bit-equal; retrained nets are not


class SeedSpreadError(ValueError):
    """The evaluation reports cannot be pooled: they differ in more than their seed, or lack the bundle."""


@dataclass(frozen=True)
class Metric:
    key: str
    label: str
    unit: str
    better: str                         # "higher" or "lower"
    read: Callable[[Mapping[str, Any]], float]


def _dec(kind: str) -> Callable[[Mapping[str, Any]], float]:
    return lambda r: float(r["decoupling"][kind]["percent_same"])


METRICS: tuple[Metric, ...] = (
    Metric("dec_id", "Dec-Id", "%", "higher", _dec("identity")),
    Metric("dec_exp", "Dec-Exp", "%", "higher", _dec("expression")),
    Metric("chance_id", "chance Id", "%", "lower", lambda r: float(r["decoupling"]["chance"]["identity"]["percent_same"])),
    Metric("chance_exp", "chance Exp", "%", "lower",
           lambda r: float(r["decoupling"]["chance"]["expression"]["percent_same"])),
    Metric("gt_exp_ratio", "GT exp. spread ratio", "", "lower", lambda r: float(r["ground_truth"]["expression_ratio"])),
    Metric("gt_id_ratio", "GT id. spread ratio", "", "lower", lambda r: float(r["ground_truth"]["identity_ratio"])),
    Metric("div", "Div", "mm", "closer to data", lambda r: float(r["diversity"]["global"])),
    Metric("div_id", "Div-Id", "mm", "closer to data", lambda r: float(r["diversity"]["identity"])),
    Metric("div_exp", "Div-Exp", "mm", "closer to data", lambda r: float(r["diversity"]["expression"])),
    Metric("sp", "Sp.", "mm", "lower", lambda r: float(r["specificity"]["mean_mm"])),
    Metric("lm0", "RMSE λ=0", "mm", "lower", lambda r: float(r["landmarks"]["0"]["rmse_mm"])),
    Metric("lm001", "RMSE λ=0.01", "mm", "lower", lambda r: float(r["landmarks"]["0.01"]["rmse_mm"])),
    Metric("lm10", "RMSE λ=10", "mm", "lower", lambda r: float(r["landmarks"]["10"]["rmse_mm"])),
    Metric("off_span", "off-span rms", "mm", "lower", lambda r: float(r["off_manifold"]["off_span_rms_mm"])),
)
_BY_KEY = {m.key: m for m in METRICS}


def _stats(values: Sequence[float]) -> dict[str, Any]:
    n = len(values)
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else None
    return {"n": n, "mean": mean, "sd": sd, "min": min(values), "max": max(values), "values": list(values)}


def _row_key(report: Mapping[str, Any], name: str) -> str:
    run = (report.get("gan_runs") or {}).get(name)
    sha = (run or {}).get("decoder_sha256")
    return f"sha256:{sha}" if sha else f"name:{name}"


def _check_poolable(reports: Sequence[tuple[str, Mapping[str, Any]]]) -> None:
    if len(reports) < 2:
        raise SeedSpreadError("need at least two evaluation reports (at different seeds)")
    first_path, first = reports[0]
    seeds: dict[int, str] = {}
    for path, d in reports:
        for field in ("sizes", "corpus", "embedding", "results"):
            if field not in d:
                raise SeedSpreadError(f"{path}: no {field!r}: not an evaluate_gan report")
        seed = int(d["sizes"].get("seed", 0))
        if seed in seeds:
            raise SeedSpreadError(f"{path} and {seeds[seed]} are both at seed {seed}: one seed counted twice")
        seeds[seed] = path
        if d["corpus"].get("key") != first["corpus"].get("key"):
            raise SeedSpreadError(f"{path} evaluated on corpus {d['corpus'].get('key')}, {first_path} on "
                                  f"{first['corpus'].get('key')}")
        a = {k: v for k, v in d["sizes"].items() if k != "seed"}
        b = {k: v for k, v in first["sizes"].items() if k != "seed"}
        if a != b:
            diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            raise SeedSpreadError(f"{path} and {first_path} differ in evaluation sizes {diff}, not only in the seed")
        for judge in ("identity", "expression"):
            t = float(d["embedding"]["thresholds"][judge]["tau"])
            t0 = float(first["embedding"]["thresholds"][judge]["tau"])
            if abs(t - t0) > TAU_TOLERANCE:
                raise SeedSpreadError(f"{path} and {first_path} were judged by different {judge} embedding nets "
                                      f"(tau {t:.6f} vs {t0:.6f}): their decoupling scores are not one measurement")


def seed_spread(*, reports: Sequence[tuple[str, Mapping[str, Any]]], bundle_sha256: str,
                bundle_label: str) -> dict[str, Any]:
    """Pool ``reports`` ((shown path, gan.evaluate JSON) pairs at distinct seeds) into per-row statistics.

    ``bundle_sha256``: the decoder.onnx sha256 of the GAN bundle whose row the goals are checked on; it must
    be in every report. Returns a JSON-able dict (``rows``: key -> name, seeds, per-metric statistics)."""
    try:
        return _seed_spread(reports=reports, bundle_sha256=bundle_sha256, bundle_label=bundle_label)
    except (KeyError, TypeError, ValueError) as e:
        if isinstance(e, SeedSpreadError):
            raise
        raise SeedSpreadError(f"an evaluation report lacks or mangles an entry the pooling reads ({e!r}): "
                              "not an evaluate_gan report of this version") from e


def _seed_spread(*, reports: Sequence[tuple[str, Mapping[str, Any]]], bundle_sha256: str,
                 bundle_label: str) -> dict[str, Any]:
    _check_poolable(reports)
    reports = sorted(reports, key=lambda pr: int(pr[1]["sizes"].get("seed", 0)))
    bundle_key = f"sha256:{bundle_sha256}"
    rows: dict[str, dict[str, Any]] = {}
    for path, d in reports:
        seed = int(d["sizes"].get("seed", 0))
        for name, res in d["results"].items():
            key = _row_key(d, name)
            row = rows.setdefault(key, {"names": [], "seeds": [], "results": []})
            if name not in row["names"]:
                row["names"].append(name)
            row["latest"] = name                 # the name of the highest seed's report shows the row
            row["seeds"].append(seed)
            row["results"].append(res)
    if bundle_key not in rows or len(rows[bundle_key]["seeds"]) != len(reports):
        have = [p for p, d in reports if any(_row_key(d, n) == bundle_key for n in d["results"])]
        raise SeedSpreadError(f"the bundle {bundle_label} (decoder.onnx sha256 {bundle_sha256[:12]}…) is a row of "
                              f"{len(have)} of the {len(reports)} reports ({', '.join(have) or 'none'}): "
                              "evaluate it at every seed (gan.evaluate --bundle)")
    out_rows: dict[str, Any] = {}
    for key, row in rows.items():
        if len(row["seeds"]) < 2:
            continue
        metrics = {}
        for m in METRICS:
            try:
                metrics[m.key] = _stats([m.read(r) for r in row["results"]])
            except (KeyError, TypeError):
                continue          # a metric an older report did not measure for this row
        out_rows[key] = {"name": row["latest"], "names": row["names"], "seeds": row["seeds"], "metrics": metrics}
        if key.startswith("name:") and row["latest"] not in ("MAE", "Linear (additive)"):
            out_rows[key]["note"] = "matched by name (no decoder sha256 in the reports)"
    data_div = {k: _stats([float(d["data"]["diversity"][k]) for _, d in reports]) for k in ("global", "identity",
                                                                                        "expression")}
    within = _within_seed_error(rows[bundle_key]["results"])
    by_seed = lambda row: dict(zip(row["seeds"], row["results"]))   # noqa: E731
    mae = rows.get("name:MAE")
    goals = _goals(bundle=out_rows[bundle_key], rows=out_rows, data_div=data_div,
                   paired=_paired(by_seed(rows[bundle_key]), by_seed(mae)) if mae else [])
    bundle_by_seed = by_seed(rows[bundle_key])
    paired_rows = {}
    for key, row in rows.items():
        pairs = _paired(bundle_by_seed, by_seed(row)) if key != bundle_key else []
        if len(pairs) >= 2:
            paired_rows[key] = {"name": row["latest"], "seeds": sorted(set(bundle_by_seed) & set(row["seeds"])),
                                "metrics": _paired_metrics(pairs)}
    return {
        "reports": [{"path": p, "seed": int(d["sizes"].get("seed", 0)), "command": d.get("command"),
                     "finished_utc": d.get("finished_utc")} for p, d in reports],
        "seeds": [int(d["sizes"].get("seed", 0)) for _, d in reports],
        "corpus": reports[0][1]["corpus"].get("key"),
        "sizes": {k: v for k, v in reports[0][1]["sizes"].items() if k != "seed"},
        "thresholds": {j: float(reports[0][1]["embedding"]["thresholds"][j]["tau"]) for j in ("identity", "expression")},
        "bundle": {"label": bundle_label, "sha256": bundle_sha256, "key": bundle_key},
        "data_diversity": data_div,
        "rows": out_rows,
        "within_seed_error": within,
        "paired": paired_rows,
        "goals": goals,
    }


def _within_seed_error(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The standard error one run's decoupling score carries from its anchors alone: std over anchors / sqrt(n)."""
    out = {}
    for kind in ("identity", "expression"):
        se = []
        for r in results:
            dd = r["decoupling"][kind]
            if "std_over_anchors" in dd and int(dd.get("n", 0)) > 0:
                se.append(float(dd["std_over_anchors"]) / math.sqrt(int(dd["n"])))
        if se:
            out[kind] = {"mean_se": sum(se) / len(se), "anchors_per_seed": int(results[0]["decoupling"][kind]["n"])}
    return out


PAIRED_METRICS = ("dec_id", "dec_exp", "gt_exp_ratio", "sp", "lm0")


def _paired_metrics(pairs: Sequence[tuple[Mapping[str, Any], Mapping[str, Any]]]) -> dict[str, Any]:
    """Bundle minus row, seed by seed (the same sampled sets), with how many seeds favour the bundle."""
    out = {}
    for mk in PAIRED_METRICS:
        m = _BY_KEY[mk]
        try:
            diff = [m.read(a) - m.read(b) for a, b in pairs]
        except (KeyError, TypeError):
            continue
        s = _stats(diff)
        s["bundle_better"] = sum((v > 0) if m.better == "higher" else (v < 0) for v in diff)
        out[mk] = s
    return out


def _paired(bundle: Mapping[int, Any], other: Mapping[int, Any]) -> list[tuple[Any, Any]]:
    """(bundle result, other result) of every seed both were measured at, in seed order."""
    return [(bundle[s], other[s]) for s in sorted(set(bundle) & set(other))]


def _goals(*, bundle: Mapping[str, Any], rows: Mapping[str, Any], data_div: Mapping[str, Any],
           paired: Sequence[tuple[Mapping[str, Any], Mapping[str, Any]]]) -> list[dict[str, Any]]:
    """The issue's goals on the bundle's row: on the mean over seeds, and how many seeds meet them alone.
    ``paired``: (bundle, MAE) results of the same seed, for the goals stated against the MAE."""
    g = bundle["metrics"]
    goals: list[dict[str, Any]] = []
    per_seed = [float(v) for v in g["dec_id"]["values"]]
    goals.append({"goal": "identity decoupling >= 98%", "mean": g["dec_id"]["mean"], "sd": g["dec_id"]["sd"],
                  "met_on_mean": identity_decoupling_met(g["dec_id"]["mean"]),
                  "seeds_met": sum(identity_decoupling_met(v) for v in per_seed),
                  "seeds": len(per_seed)})
    mae = rows.get("name:MAE")
    if mae is not None and len(paired) >= 2:
        diff = [_dec("expression")(a) - _dec("expression")(b) for a, b in paired]
        s = _stats(diff)
        goals.append({"goal": "expression decoupling well above the multilinear model (>= 10 points)",
                      "mean": s["mean"], "sd": s["sd"], "met_on_mean": expression_margin_met(s["mean"]),
                      "seeds_met": sum(expression_margin_met(v) for v in diff), "seeds": len(diff), "paired": "GAN - MAE, points"})
        sp = [float(a["specificity"]["mean_mm"]) - float(b["specificity"]["mean_mm"]) for a, b in paired]
        s = _stats(sp)
        goals.append({"goal": "specificity no worse than the multilinear model", "mean": s["mean"], "sd": s["sd"],
                      "met_on_mean": specificity_met(g["sp"]["mean"], mae["metrics"]["sp"]["mean"]),
                      "seeds_met": sum(specificity_met(float(a["specificity"]["mean_mm"]), float(b["specificity"]["mean_mm"]))
                                       for a, b in paired),
                      "seeds": len(sp), "paired": "GAN - MAE, mm"})
    ratios = {k: g[m]["mean"] / data_div[k]["mean"] for k, m in (("global", "div"), ("identity", "div_id"),
                                                                 ("expression", "div_exp"))}
    goals.append({"goal": "diversity close to the training data's (each ratio within 20%)", "ratios": ratios,
                  "met_on_mean": all(diversity_ratio_met(v) for v in ratios.values())})
    return goals


def _fmt(s: Mapping[str, Any] | None, *, digits: int) -> str:
    if s is None:
        return "–"
    sd = "" if s["sd"] is None else f" ± {s['sd']:.{digits}f}"
    return f"{s['mean']:.{digits}f}{sd}"


_DIGITS = {"%": 1, "mm": 2, "": 2}


def _goal_line(gl: Mapping[str, Any]) -> str:
    verdict = "met on the mean" if gl["met_on_mean"] else "**missed on the mean**"
    if "ratios" in gl:
        r = gl["ratios"]
        return (f"- {gl['goal']}: ratios {r['global']:.2f} / {r['identity']:.2f} / {r['expression']:.2f} "
                f"(global / same identity / same expression, means) — {verdict}.")
    sd = "" if gl["sd"] is None else f" ± {gl['sd']:.2f}"
    what = f"{gl['paired']} {gl['mean']:+.2f}{sd}" if "paired" in gl else f"{gl['mean']:.2f}{sd}"
    return f"- {gl['goal']}: {what} — {verdict}; met at {gl['seeds_met']} of {gl['seeds']} seeds alone."


def render(d: Mapping[str, Any], *, command: str) -> str:
    seeds = ", ".join(str(s) for s in d["seeds"])
    L = ["# Chapter-5 GAN: the evaluation table over sampling seeds", "",
         f"Generated by `{command}` (run from `training/`); it reads the evaluation reports below and measures "
         "nothing itself. Every figure is the mean ± the sample standard deviation over the seeds, from those "
         "reports' JSON.", "",
         f"Seeds {seeds} (one `evaluate_gan` run each, same protocol and sizes, corpus `{d['corpus']}`, the same "
         f"embedding nets: identity τ = {d['thresholds']['identity']:.4f}, expression τ = "
         f"{d['thresholds']['expression']:.4f}):", ""]
    for r in d["reports"]:
        L.append(f"- seed {r['seed']}: `{r['path']}` (finished {r['finished_utc']}): `{r['command']}`")
    L += ["", "| model | seeds | " + " | ".join(f"{m.label}{' ' + m.unit if m.unit else ''}" for m in METRICS) + " |",
          "|---|---|" + "---|" * len(METRICS)]
    dd = d["data_diversity"]
    L.append("| Training data (corpus) | " + str(len(d["seeds"])) + " | " + " | ".join(
        _fmt(dd[{"div": "global", "div_id": "identity", "div_exp": "expression"}[m.key]], digits=2)
        if m.key in ("div", "div_id", "div_exp") else "–" for m in METRICS) + " |")
    for key, row in d["rows"].items():
        name = f"**{row['name']}**" if key == d["bundle"]["key"] else row["name"]
        L.append(f"| {name} | {len(row['seeds'])} | " + " | ".join(
            _fmt(row["metrics"].get(m.key), digits=_DIGITS[m.unit]) for m in METRICS) + " |")
    L += ["", "Per-seed values of the decoupling scores (seed: value):", ""]
    for key, row in d["rows"].items():
        for mk in ("dec_id", "dec_exp"):
            s = row["metrics"].get(mk)
            if s is not None:
                vals = ", ".join(f"{sd}: {v:.1f}" for sd, v in zip(row["seeds"], s["values"]))
                L.append(f"- {row['name']}, {_BY_KEY[mk].label}: {vals} (range {s['min']:.1f}–{s['max']:.1f})")
    if d.get("paired"):
        L += ["", "Paired differences, this bundle minus the row, seed by seed on the seeds both were measured at "
                  "(same sampled anchors, pairs and targets), mean ± sd; in brackets the seeds at which the bundle is "
                  "better:", "",
              "| row | seeds | " + " | ".join(f"Δ {_BY_KEY[k].label}" for k in PAIRED_METRICS) + " |",
              "|---|---|" + "---|" * len(PAIRED_METRICS)]
        for key, pr in d["paired"].items():
            cells = []
            for k in PAIRED_METRICS:
                s = pr["metrics"].get(k)
                unit = _BY_KEY[k].unit
                cells.append("–" if s is None else
                             f"{s['mean']:+.{_DIGITS[unit]}f} ± {s['sd']:.{_DIGITS[unit]}f} ({s['bundle_better']}/{s['n']})")
            L.append(f"| {pr['name']} | {', '.join(str(x) for x in pr['seeds'])} | " + " | ".join(cells) + " |")
    names = {key: row["names"] for key, row in d["rows"].items() if len(row["names"]) > 1}
    if names:
        L += ["", "Rows matched across reports by the sha256 of their decoder.onnx under other names:", ""]
        L += [f"- {' = '.join(v)}" for v in names.values()]
    w = d["within_seed_error"]
    if w:
        L += ["", "Within one run, the decoupling score of the bundle carries a standard error from its anchor codes "
                  "alone (std over anchors / √anchors, mean over the seeds): "
              + "; ".join(f"{k} ±{v['mean_se']:.2f} points ({v['anchors_per_seed']} anchors)" for k, v in w.items())
              + ". A spread over seeds of that size is sampling, not a different model."]
    L += ["", f"## Against the goals (bundle {d['bundle']['label']}, decoder.onnx sha256 "
              f"{d['bundle']['sha256'][:12]}…)", ""]
    L += [_goal_line(gl) for gl in d["goals"]]
    return "\n".join(L) + "\n"


def card_section(d: Mapping[str, Any], *, report: str) -> str:
    """The model card's "Measured across evaluation seeds" section: the bundle's row and its goals."""
    row = d["rows"][d["bundle"]["key"]]
    m = row["metrics"]
    mae = d["rows"].get("name:MAE")
    seeds = ", ".join(str(s) for s in d["seeds"])
    L = [CARD_BEGIN, "## Measured across evaluation seeds", "",
         f"The evaluation above is one draw of its sampled sets. Re-measured with the same protocol and embedding "
         f"nets at seeds {seeds} (`{report}`), mean ± standard deviation over the seeds; where a verdict of the "
         "single evaluation above differs from the mean here, the mean is the better estimate:", "",
         "| model | Dec-Id % | Dec-Exp % | GT exp. spread ratio | Sp. (mm) | landmark RMSE λ=0 (mm) |",
         "|---|---|---|---|---|---|"]
    for label, mm in (("this bundle", m), ("MAE", mae["metrics"] if mae else None)):
        if mm is None:
            continue
        L.append(f"| {label} | {_fmt(mm.get('dec_id'), digits=1)} | {_fmt(mm.get('dec_exp'), digits=1)} | "
                 f"{_fmt(mm.get('gt_exp_ratio'), digits=2)} | {_fmt(mm.get('sp'), digits=2)} | "
                 f"{_fmt(mm.get('lm0'), digits=2)} |")
    L += ["", "Per seed, Dec-Id of this bundle: " + ", ".join(
        f"{s}: {v:.1f}" for s, v in zip(row["seeds"], m["dec_id"]["values"])) + ".", ""]
    L += [_goal_line(gl) for gl in d["goals"]]
    for key, pr in (d.get("paired") or {}).items():
        if not key.startswith("sha256:"):
            continue          # the other GAN bundles evaluated beside this one (e.g. the one it replaced)
        pm = pr["metrics"]
        L.append(f"- Against {pr['name']}, seed by seed at seeds {', '.join(str(x) for x in pr['seeds'])}: "
                 + "; ".join(f"{_BY_KEY[k].label} {pm[k]['mean']:+.{_DIGITS[_BY_KEY[k].unit]}f}"
                             f"{ {'%': ' points', 'mm': ' mm'}.get(_BY_KEY[k].unit, '')}"
                             f" (better at {pm[k]['bundle_better']} of {pm[k]['n']})" for k in PAIRED_METRICS if k in pm)
                 + ".")
    L.append(CARD_END)
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--eval", type=Path, action="append", required=True, metavar="REPORT.json",
                    help="a gan.evaluate JSON (repeatable, one per seed)")
    ap.add_argument("--gan-bundle", type=Path, default=DEFAULT_BUNDLE,
                    help="the bundle whose row the goals are checked on (matched by its decoder.onnx sha256)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--card", type=Path, default=None, help="model card to write the summary section into")
    a = ap.parse_args(argv)
    reports = []
    for p in a.eval:
        try:
            reports.append((shown_path(p), json.loads(Path(p).read_text())))
        except (OSError, json.JSONDecodeError) as e:
            ap.error(f"{p}: {e}")
    onnx = a.gan_bundle / "decoder.onnx"
    if not onnx.is_file():
        ap.error(f"{a.gan_bundle}: no decoder.onnx")
    try:
        d = seed_spread(reports=reports, bundle_sha256=hashlib.sha256(onnx.read_bytes()).hexdigest(), bundle_label=f"`{shown_path(a.gan_bundle)}`")
    except SeedSpreadError as e:
        ap.error(str(e))
    parts = ["python -m mien_training.gan.seed_spread_report", *(f"--eval {p}" for p in a.eval)]
    if a.gan_bundle != DEFAULT_BUNDLE:
        parts.append(f"--gan-bundle {a.gan_bundle}")
    if a.out != DEFAULT_OUT:
        parts.append(f"--out {a.out}")
    command = " ".join(parts)
    write_markdown_and_json(a.out, markdown=render(d, command=command), data={"command": command, **d})
    print(f"wrote {a.out} and {a.out.with_suffix('.json')}")
    if a.card is not None:
        update_card_section(a.card, card_section(d, report=shown_path(a.out)), begin=CARD_BEGIN, end=CARD_END)
        print(f"wrote the seed-spread section of {a.card}")


if __name__ == "__main__":
    main()
