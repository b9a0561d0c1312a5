"""The GAN bundle's model card (``MODEL_CARD.md``): what the export knows about the model, as markdown.

``gan_model_card`` assembles it from the checkpoint's config, step, label names and training history,
the evaluation JSON of ``mien_training.gan.evaluate`` (``training/reports/gan.json``: the metrics table
and its goals), the training run's own checks (``run_checks``: last eval record of ``metrics.jsonl``,
``gan.sanity``'s file) and the export checks. ``fmt_value`` / ``flatten`` render the settings table.
Distances in mm.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Mapping, Sequence

from .. import REPO_ROOT
from ..bundles.gan import FACTOR_DESCRIPTIONS, FACTORS, GanTemplate
from ..gan.checkpoint import run_dir_of, sanity_path
from ..gan.evaluate import goal_lines
from ..report_files import shown_path
from .onnx_export import OPSET

__all__ = ["gan_model_card", "run_checks", "metrics_section", "metric_weaknesses", "fmt_value", "flatten"]


def fmt_value(v: Any) -> str:
    """A setting's value as the card's table shows it (floats to 4 significant digits, long lists counted)."""
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        if len(v) > 8:
            return f"[{len(v)} values]"
        return "[" + ", ".join(fmt_value(x) for x in v) + "]"
    return str(v)


def flatten(d: Any, prefix: str = "", depth: int = 0, limit: int = 4) -> list[tuple[str, Any]]:
    """Nested mappings (up to ``limit`` deep) as ``("a.b.c", value)`` pairs, in order."""
    if isinstance(d, Mapping) and depth < limit:
        out = []
        for k, v in d.items():
            out += flatten(v, f"{prefix}.{k}" if prefix else str(k), depth + 1, limit)
        return out
    return [(prefix, d)]


def metrics_section(metrics: Mapping[str, Any] | None, metrics_path: Path, *, run_dir: Path | None = None,
                     step: int | None = None, row: str | None = None, bundle_dir: Path | None = None) -> list[str]:
    """The card's metrics: the evaluation table of ``training/reports/gan.json`` (schema of
    ``mien_training.gan.evaluate``; any other JSON is listed key by key), with a warning when the
    evaluated checkpoint is not the exported one. ``row`` names the bundle's row directly (a bundle
    evaluated as a bundle, ``gan.evaluate --bundle``); otherwise it is the row of ``run_dir``."""
    rel = shown_path(metrics_path)
    if not metrics:
        return [f"**Not yet evaluated**: `{rel}` did not exist when this bundle was exported; re-export after"
                " the evaluation to fill this section.", ""]
    try:
        return _evaluation_table(metrics, rel=rel, run_dir=run_dir, step=step, row=row, bundle_dir=bundle_dir)
    except (KeyError, TypeError, ValueError, AttributeError):
        pass
    lines = [f"From `{rel}`:", ""]
    rows = [(k, v) for k, v in flatten(metrics) if isinstance(v, (int, float, str, bool)) or
            (isinstance(v, list) and len(v) <= 8 and all(isinstance(x, (int, float, str)) for x in v))]
    lines += ["| metric | value |", "|---|---|"] + [f"| {k} | {fmt_value(v)} |" for k, v in rows[:80]]
    if len(rows) > 80:
        lines.append(f"| ... | {len(rows) - 80} more in `{rel}` |")
    return lines + [""]


def _evaluation_table(m: Mapping[str, Any], *, rel: str, run_dir: Path | None, step: int | None,
                      row: str | None = None, bundle_dir: Path | None = None) -> list[str]:
    res, data = m["results"], m["data"]
    this = None
    for name, info in (m.get("gan_runs") or {}).items():
        if row is not None and name == row:
            this = (name, info)
        elif row is None and run_dir is not None and Path(str(info["run"])).name == Path(run_dir).name:
            this = (name, info)
    lines = [f"From `{rel}` (`{str(m.get('command', 'python -m mien_training.gan.evaluate')).strip()}`, finished"
             f" {m.get('finished_utc', '?')} UTC; the report with the protocol: `{Path(rel).with_suffix('.md')}`).", ""]
    if this is None:
        lines += ["**The evaluation does not list this run**: the numbers below describe other models.", ""]
    else:
        name, info = this
        same = step is None or info.get("step") is None or int(info["step"]) == int(step)
        if info.get("bundle"):
            lines += [f"This bundle is the row **{name}** (evaluated as the bundle `{info['bundle']}`, decoder.onnx"
                      f" sha256 {str(info.get('decoder_sha256', '?'))[:12]}…).", ""]
        else:
            lines += [f"This bundle is the row **{name}** (`{info['run']}`, evaluated at step {info['step']}"
                      + ("" if same else f"; **the exported checkpoint is at step {step}: re-run the evaluation**")
                      + ").", ""]
    lines += ["| model | Dec-Id % | Dec-Exp % | GT exp. spread ratio | Div / Div-Id / Div-Exp (mm) | Sp. (mm) |"
              " landmark RMSE λ=0 / 0.01 / 10 (mm) |", "|---|---|---|---|---|---|---|"]
    dv, gt = data["diversity"], data["ground_truth"]
    lines.append(f"| training data (corpus) | – | – | {gt['expression_ratio']:.2f} | {dv['global']:.2f} /"
                 f" {dv['identity']:.2f} / {dv['expression']:.2f} | – | – |")
    for name, r in res.items():
        g, v, lm = r["ground_truth"], r["diversity"], r["landmarks"]
        bold = "**" if this is not None and name == this[0] else ""
        lines.append(f"| {bold}{name}{bold} | {r['decoupling']['identity']['percent_same']:.1f} |"
                     f" {r['decoupling']['expression']['percent_same']:.1f} | {g['expression_ratio']:.2f} |"
                     f" {v['global']:.2f} / {v['identity']:.2f} / {v['expression']:.2f} |"
                     f" {r['specificity']['mean_mm']:.2f} | {lm['0']['rmse_mm']:.2f} / {lm['0.01']['rmse_mm']:.2f} /"
                     f" {lm['10']['rmse_mm']:.2f} |")
    if this is not None and "viseme_only" in res[this[0]]["decoupling"]:
        dd = res[this[0]]["decoupling"]
        lines += ["", f"Expression decoupling with only the expression code fixed:"
                      f" {dd['expression_only']['percent_same']:.1f}%, only the viseme code fixed:"
                      f" {dd['viseme_only']['percent_same']:.1f}%."]
    lines += ["", "Dec-Id / Dec-Exp: % of face pairs sharing the identity (expression) code judged the same by"
              " embedding networks (thesis section 5.4.3); GT spread ratio: spread of the ground-truth ICT expression"
              " weights read out of faces that share the expression code, relative to all faces (lower = better"
              " decoupled); Div: mean vertex distance of random pairs / pairs sharing identity / sharing expression;"
              " Sp.: specificity (distance of samples to the closest training face); landmark RMSE: sparse-landmark"
              " fitting (eq. 5.13) at three regularisation weights. Thesis' own numbers and the protocol's differences:"
              f" `{Path(rel).with_suffix('.md')}`.", ""]
    missing = m.get("missing") or []
    if missing:
        lines += ["Not evaluated: " + "; ".join(f"{x['name']} ({x['why']})" for x in missing) + ".", ""]
    if bundle_dir is not None and (Path(bundle_dir) / "decoder.onnx").is_file():
        # rows evaluated from this very folder before this export wrote another decoder into it
        sha = hashlib.sha256((Path(bundle_dir) / "decoder.onnx").read_bytes()).hexdigest()
        prev = [f"{n} (decoder.onnx sha256 {str(i.get('decoder_sha256'))[:12]}…)"
                for n, i in (m.get("gan_runs") or {}).items()
                if i.get("bundle") and str(i["bundle"]) == shown_path(Path(bundle_dir))
                and i.get("decoder_sha256") not in (None, sha)]
        if prev:
            lines += ["Evaluated from this folder before this export replaced its decoder (so not this bundle: its"
                      " previous version, kept in the repository's history): " + "; ".join(prev) + ".", ""]
    goals: list[str] = []
    if this is not None and this[1].get("bundle"):
        try:
            goals = goal_lines(m, primary=this[0])
        except (KeyError, TypeError, ValueError, AttributeError):
            goals = []
    if goals:
        lines += [f"Against the evaluation's goals (this bundle's row of `{rel}`):", "", *goals, ""]
    else:
        goals = _report_section(REPO_ROOT / Path(rel).with_suffix(".md"), "## Against the goals")
        if goals:
            lines += [f"Against the evaluation's goals (from `{Path(rel).with_suffix('.md')}`):", "", *goals, ""]
    return lines


def metric_weaknesses(metrics: Mapping[str, Any] | None, *, run_dir: Path | None, step: int | None,
                       rel: str = "training/reports/gan.json", row: str | None = None) -> list[str]:
    """Weakness bullets comparing this run's evaluation row (or the row named ``row``) with the MAE row of
    the evaluation ``rel``."""
    try:
        res = metrics["results"]  # type: ignore[index]
        name = row if row is not None else next(
            n for n, i in metrics["gan_runs"].items()  # type: ignore[index]
            if run_dir is not None and Path(str(i["run"])).name == Path(run_dir).name)
        g, m = res[name], res["MAE"]
        worse = []
        for label, a, b, higher in (
                ("identity decoupling", g["decoupling"]["identity"]["percent_same"],
                 m["decoupling"]["identity"]["percent_same"], True),
                ("expression decoupling", g["decoupling"]["expression"]["percent_same"],
                 m["decoupling"]["expression"]["percent_same"], True),
                ("specificity", g["specificity"]["mean_mm"], m["specificity"]["mean_mm"], False),
                ("landmark fitting (λ=0)", g["landmarks"]["0"]["rmse_mm"], m["landmarks"]["0"]["rmse_mm"], False)):
            if (a < b) if higher else (a > b):
                worse.append(f"{label} {a:.1f}% vs {b:.1f}%" if higher else f"{label} {a:.2f} mm vs {b:.2f} mm")
    except (KeyError, TypeError, StopIteration, AttributeError):
        return []
    if not worse:
        return []
    at = f"At {step} steps this GAN" if step is not None else "This GAN"
    return [f"{at} is behind ict-mae on " + "; ".join(worse) + f" ({rel}):"
            " prefer ict-mae for fitting and identity work; this bundle is for exploring the label-conditioned"
            " factors and presets."]


def _report_section(path: Path, heading: str) -> list[str]:
    """The non-empty lines under ``heading`` of a markdown report, up to the next ``## ``."""
    if not path.is_file():
        return []
    out, inside = [], False
    for line in path.read_text().splitlines():
        if line.strip() == heading:
            inside = True
            continue
        if inside and line.startswith("## "):
            break
        if inside and line.strip():
            out.append(line)
    return out


def run_checks(run: Path, *, step: int | None, training_eval: bool = True) -> dict:
    """The training run's own checks of the exported step: the last ``"eval"`` record of that
    step in ``metrics.jsonl`` (critic classifier accuracies on real and generated faces) and the
    sanity file of ``python -m mien_training.gan.sanity`` (``sanity.json`` for the run's
    ``checkpoint.pt``, ``sanity_<stem>.json`` for a kept checkpoint file), each only if it is of
    ``step``. ``run``: a run directory or one of its checkpoint files. ``training_eval=False``: no
    ``metrics.jsonl`` record is read (a weight average has none of its own: a record of its step in the
    folder would be another generator's)."""
    out: dict[str, Any] = {}
    mj = run_dir_of(run) / "metrics.jsonl"
    if training_eval and mj.is_file():
        evals = []
        for line in mj.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue
            if r.get("kind") == "eval" and (step is None or int(r.get("step", -1)) == int(step)):
                evals.append(r)
        if evals:
            out["eval"] = evals[-1]
    sj = sanity_path(run)
    if sj.is_file():
        try:
            sd = json.loads(sj.read_text())
        except json.JSONDecodeError:
            sd = {}
        if sd and (step is None or int(sd.get("step", -1)) == int(step)):
            out["sanity"] = sd
            out["sanity_file"] = sj.name
    return out


def _config_changes(before: Mapping[str, Any], after: Mapping[str, Any]) -> list[str]:
    """``key: old -> new`` for every flattened setting that differs (the optimiser's bookkeeping excluded)."""
    skip = ("optim.steps", "optim.threads", "optim.keep_steps", "optim.checkpoint_every_s", "optim.log_every",
            "optim.eval_every")
    norm = lambda d: json.loads(json.dumps(dict(d), default=str))   # noqa: E731  (tuples vs lists, as stored)
    a, b = dict(flatten(norm(before))), dict(flatten(norm(after)))
    return [f"{k}: {fmt_value(a.get(k))} -> {fmt_value(b.get(k))}" for k in sorted(set(a) | set(b))
            if k not in skip and a.get(k) != b.get(k)]


def _history_lines(history: Sequence[Mapping[str, Any]], *, step: int | None, config: Mapping[str, Any],
                   rel: str) -> list[str]:
    """The card's "Training history" from ``run_history``: one bullet per record; the settings of each start
    that differ from the exported checkpoint's."""
    if not history:
        return []
    lines = [f"Training history (`{rel}`; each start or resume of the run up to the exported step {step}):", ""]
    for r in history:
        if r.get("kind") == "origin":
            lines.append(f"- step {r.get('step')}: {r.get('note', '')}")
            continue
        sub = r.get("output_subspace")
        said = ("no output subspace" if not sub else
                f"output subspace rank {sub.get('rank')} " + ("fitted at this start" if sub.get("fitted_here")
                                                             else "read from the checkpoint"))
        diff = _config_changes(r.get("config") or {}, config)
        lines.append(f"- from step {r.get('step')} ({'resumed' if r.get('resumed') else 'new run'},"
                     f" {r.get('utc', '?')}, {r.get('threads', '?')} thread(s)"
                     + (f" on {r['device']}" if r.get("device", "cpu") != "cpu" else "") + f"): {said}"
                     + (f"; settings then, changed by the exported step: {'; '.join(diff)}" if diff else "")
                     + (f"; {r['note']}" if r.get("note") else "") + ".")
    return lines + [""]


def _run_checks_lines(rc: Mapping[str, Any], run_rel: str) -> tuple[list[str], list[str]]:
    """(card section, weakness bullets) from ``run_checks``."""
    lines, weak = [], []
    ev, sa = rc.get("eval"), rc.get("sanity")
    if not ev and not sa:
        return lines, weak
    # name only the files the checks were read from (a weight average has a sanity file, no eval record)
    sources = ([f"`{run_rel}/metrics.jsonl`"] if ev else []) + (
        [f"`{run_rel}/{rc.get('sanity_file', 'sanity*.json')}` of `gan.sanity`"] if sa else [])
    lines += [f"Quick checks of the training run at the exported step ({', '.join(sources)};"
              " not the evaluation protocol):", ""]
    if ev:
        facs = [f for f in ("identity", "expression", "viseme") if f"acc_fake_{f}" in ev]
        lines += ["| critic classifier accuracy | " + " | ".join(facs) + " |", "|---" * (len(facs) + 1) + "|"]
        for key, label in (("acc_real_train_{}", "real train faces"), ("acc_real_heldout_{}", "real held-out faces"),
                           ("acc_fake_{}", "G(fixed label code)")):
            vals = [ev.get(key.format(f)) for f in facs]
            lines.append(f"| {label} | " + " | ".join("–" if v is None else f"{100 * v:.1f}%" for v in vals) + " |")
        lines.append("")
        for f in facs:
            a = ev.get(f"acc_fake_{f}")
            if a is not None and a < 0.5:
                weak.append(f"The critic recognises the {f} label in only {100 * a:.0f}% of generated faces"
                            f" (fixed {f} codes): the `{'emotion' if f == 'expression' else f}` presets do not"
                            " reliably reproduce their training label.")
    if sa:
        diag = sa.get("expression_diag_cosine") or {}
        if diag:
            lines.append("Emotion fields (mean G(T^id, T^exp_e) - G(T^id, T^exp_neutral) over training identities) vs the"
                         " corpus' apex-minus-neutral fields: cosine " + ", ".join(f"{k} {v:.2f}" for k, v in diag.items())
                         + f"; {sa.get('expression_argmax_matches', '?')} of {len(diag)} emotions point most towards"
                         " their own real field.")
            m = sa.get("expression_argmax_matches")
            if isinstance(m, int) and m < len(diag):
                weak.append(f"Emotion presets do not look like their emotion yet: only {m} of {len(diag)} generated"
                            " emotion fields are closest (cosine) to the real field of the same emotion"
                            + (f"; happiness moves the mouth corners {sa['happiness_mouth_corners_fake']['dy_mm']:+.1f}"
                               f" mm vertically (real smile {sa['happiness_mouth_corners_real']['dy_mm']:+.1f} mm)"
                               if "happiness_mouth_corners_fake" in sa and "happiness_mouth_corners_real" in sa else "")
                            + ". The presets are the model's label codes, not the corpus recipes.")
        if "specificity_mm_samples" in sa:
            lines.append(f"Specificity (mean distance of prior samples to the nearest training face):"
                         f" {sa['specificity_mm_samples']:.2f} mm, real held-out faces"
                         f" {sa.get('specificity_mm_heldout_real', float('nan')):.2f} mm, the mean face alone"
                         f" {sa.get('specificity_mm_reference_face', float('nan')):.2f} mm. Diversity of samples"
                         f" {sa.get('diversity_mm_samples', float('nan')):.2f} mm vs real train pairs"
                         f" {sa.get('diversity_mm_real_train', float('nan')):.2f} mm.")
            if sa["specificity_mm_samples"] > sa.get("specificity_mm_heldout_real", float("inf")):
                weak.append(f"Samples lie farther from the training faces ({sa['specificity_mm_samples']:.1f} mm) than"
                            f" real unseen faces do ({sa['specificity_mm_heldout_real']:.1f} mm): not every prior"
                            " sample is a plausible face.")
        lines.append("")
    return lines, weak


def gan_model_card(*, config: Mapping[str, Any], step: int | None, label_names: Mapping[str, Sequence[str]],
                   factor_dims: Mapping[str, int], ablation: Any, corpus_key: str, metrics: Mapping[str, Any] | None,
                   metrics_path: Path, checks: Mapping[str, Any], sizes: Mapping[str, int], template: GanTemplate,
                   presets: Sequence[dict], effects: Mapping[str, dict] | None = None,
                   run_dir: Path | None = None, run_check: Mapping[str, Any] | None = None,
                   metrics_row: str | None = None, bundle_dir: Path | None = None,
                   history: Sequence[Mapping[str, Any]] | None = None, history_file: Path | None = None,
                   averaged_from: Sequence[Mapping[str, Any]] | None = None) -> str:
    """MODEL_CARD.md of the GAN bundle (the folder ``bundle_dir``, once its decoder is written): every number
    comes from the checkpoint, the evaluation report or the export checks passed in. ``history``: the records
    of ``history_file`` (``run_history``). ``averaged_from``: the sources (path, step) of a weight-averaged
    generator (``gan.weight_average``)."""
    emo = list(label_names.get("expression", []))
    vis = list(label_names.get("viseme", []))
    n_id_presets = sum(p["group"] == "identity" for p in presets)
    cmp = checks.get("compare", {})
    fold = checks.get("cast_folding", {})
    conv = checks.get("conversion", {})
    lat = checks.get("latency", {})
    cfg_rows = [f"| {k} | {fmt_value(v)} |" for k, v in flatten(dict(config))]
    lab = dict(config.get("labels", {}) or {})
    gcfg = dict(config.get("generator", {}) or {})
    loss = dict(config.get("loss", {}) or {})
    opt = dict(config.get("optim", {}) or {})
    dcfg = dict(config.get("discriminator", {}) or {})
    lines = [
        "# ICT label-conditioned GAN (ict-gan)",
        "",
        "A decoupled 3D face model learned by adversarial training (Fernandez-Abrevaya 2020, ch. 5; Fernandez Abrevaya"
        " et al., 'A decoupled 3D facial shape model by adversarial training', ICCV 2019), extended with a viseme"
        " factor: a generator G(identity, expression, viseme, noise) -> 9409 vertices (mm). Each labelled factor"
        " has one fixed code per label class (T^id, T^exp, T^vis); the emotion and viseme codes are this bundle's"
        " presets. There is no encoder.",
        "",
        "## Training data",
        "",
        "Synthesized from the **ICT Face Model** (ICT-FaceKit, USC Institute for Creative Technologies, MIT license;"
        " https://github.com/ICT-VGL/ICT-FaceKit). No scans of real people were used; the ICT model itself was built"
        " from scans by USC ICT. The corpus (`mien_training.corpus`, described in `training/reports/corpus.md`):"
        " ICT identity weights ~ N(0, I) over the 100 ICT identity modes (230 identities: 200 train, 10 val, 20 test,"
        " split by identity), the 25 labelled tensor expressions (neutral + 6 EMFACS emotions x 4 intensities),"
        " single ARKit units, the 14 visemes and unlabelled random mixtures, transferred to each identity by"
        " deformation transfer; the ICT full face area (9409 vertices, 18461 triangles) in mm, rigidly aligned"
        " (generalized Procrustes)." + (f" Corpus cache key of the training run: `{corpus_key}`." if corpus_key else ""),
        "",
        "## Factors and labels",
        "",
        "| factor | dim | prior | meaning |",
        "|---|---|---|---|",
        *[f"| {f} | {factor_dims[f]} | N(0, I) | {FACTOR_DESCRIPTIONS[f]} |" for f in FACTORS],
        "",
        f"- emotion labels ({len(emo)}): {', '.join(emo)}; each owns one fixed expression code T^exp[c], shipped"
        " as the `emotion` presets (factor `expression`). Labelled samples: neutral and the emotion samples of"
        f" intensity >= {lab.get('expression_min_intensity', '?')} (of 1..4), a random"
        f" {100 * float(lab.get('expression_label_fraction', float('nan'))):.0f}% of the train samples (the thesis"
        " labels ~7%); intensity is not a label, so a preset is the label's one code and t scales it;",
        f"- viseme labels ({len(vis)}): {', '.join(vis)} (`sil` on the neutral samples); each owns one fixed code"
        " T^vis[c], shipped as the `viseme` presets (factor `viseme`, named `viseme_<label>`);"
        + (" every viseme sample is labelled;" if lab.get("viseme_label_fraction") is None else
           f" a random {100 * float(lab['viseme_label_fraction']):.0f}% of the viseme samples are labelled;"),
        f"- identity: {len(label_names.get('identity', []))} training identities own fixed codes T^id[c] (the"
        f" first {n_id_presets} are shipped as `identity` presets); new identities come from the N(0, I) prior;",
        "- training (thesis section 5.3.3, extended to three factors): per generator step one labelled factor f"
        " (cycling identity -> expression -> viseme) takes fixed codes T^f[c], the others prior codes N(0, I); the"
        " critic's classifier heads C_f must recognise c in G's output (classification + feature losses), meant to tie"
        " each factor to its labels and decouple it from the others (how far it does: the metrics below). Codes between the fixed ones are the prior's"
        " territory; the editor applies a preset with intensity t as `prior_mean + t (preset - prior_mean)` ="
        " `t * preset`.",
        "",
        "## Architecture and training settings",
        "",
        f"Read from the checkpoint (`{shown_path(run_dir) if run_dir else 'run directory'}`): {step} generator steps"
        f" (each after {opt.get('d_steps_per_g_step', '?')} critic steps), batch {opt.get('batch_size', '?')},"
        f" Adam lr {opt.get('lr', '?')}, betas {fmt_value(opt.get('betas'))}; ablation: {fmt_value(ablation)}.",
        "",
        *([f"Generator weights: the element-wise mean of the {len(averaged_from)} generators of steps"
           f" {', '.join(str(a.get('step')) for a in averaged_from)} of"
           f" `{shown_path(Path(str(averaged_from[-1].get('path'))).parent)}` (`training/mien_training/gan/weight_average.py`;"
           " averaging the late iterates of GAN training, Yazıcı et al., ICLR 2019); the settings and step count"
           " above are the last one's, and the training history below is that run's.", ""]
          if averaged_from else []),
        f"- generator (thesis Appendix A.1 (a)): z = concat(identity, expression, viseme, noise)"
        f" ({sum(int(v) for v in factor_dims.values())}) -> Linear({gcfg.get('hidden', '?')}) ->"
        f" LeakyReLU({gcfg.get('leaky_slope', '?')}) -> Linear(3 x {template.vertex_count}) x"
        f" {gcfg.get('displacement_scale_mm', '?')} mm, added to a reference mesh (the mean training face,"
        " a buffer of the network);",
        f"- critic (Appendix A.1 (b)): the {dcfg.get('image_size', '?')}^2 geometry image of the mesh (harmonic UV"
        " map of the template), conv blocks"
        f" {fmt_value(dcfg.get('shared_channels'))} shared, {fmt_value(dcfg.get('branch_channels'))} per branch (real/fake and"
        " one classifier per labelled factor), instance noise"
        f" {dcfg.get('instance_noise', '?')}; WGAN-GP (gradient penalty {loss.get('gp_weight', '?')});",
        f"- generator loss (eq. 5.8): lambda_1 {loss.get('lambda_1', '?')} adversarial + lambda_2"
        f" {loss.get('lambda_2', '?')} classification + lambda_3 {loss.get('lambda_3', '?')} feature loss + lambda_4"
        f" {loss.get('lambda_4', '?')} {loss.get('laplacian', '')} Laplacian regulariser"
        f" ({loss.get('laplacian_weighting', 'vertex')}-weighted over the vertices, displacements in units of"
        f" {loss.get('laplacian_unit_mm', '?')} mm); critic classification"
        f" lambda_C {loss.get('lambda_c', '?')} (King & Zeng class weights).",
        *([f"- same-identity pair critic (ours, not in the thesis; `training/mien_training/gan/pair_critic.py`):"
           f" a WGAN-GP critic on the concatenated geometry images of two faces sharing an identity (real: two"
           f" samples of one training identity; generated: a shared prior identity code, every other code"
           f" independent), {loss.get('pair_count', '?')} pairs per step, weight lambda_pair"
           f" {loss.get('lambda_pair')} in the generator loss."] if float(loss.get("lambda_pair", 0) or 0) > 0 else []),
        *([f"- output subspace in training (ours, not in the thesis; `training/mien_training/gan/output_subspace.py`):"
           f" every face G makes is projected, inside the network and during training, onto the principal subspace"
           f" of the training faces (rank {checks.get('output_subspace_rank', '?')}, the smallest that reconstructs the"
           f" validation faces to {gcfg.get('output_subspace_tolerance_mm')} mm rms), so the critic, its classifiers"
           " and the Laplacian term only see faces in it; the projection is folded into the last linear layer at"
           " export (same graph and runtime)."] if gcfg.get("output_subspace_tolerance_mm") is not None else []),
        "",
        *_history_lines(history or [], step=step, config=config,
                        rel=shown_path(history_file) if history_file is not None else "history.jsonl"),
        "All settings:",
        "",
        "| setting | value |",
        "|---|---|",
        *cfg_rows,
        "",
        "## Measured metrics",
        "",
        *metrics_section(metrics, metrics_path, run_dir=run_dir, step=step, row=metrics_row, bundle_dir=bundle_dir),
    ]
    rc_lines, rc_weak = _run_checks_lines(run_check or {}, shown_path(run_dir_of(run_dir)) if run_dir else "run")
    lines += rc_lines
    if effects:
        emo_fx = [(k, v) for k, v in effects.items() if "vs" in v and v["vs"] == "neutral"]
        vis_fx = [(k, v) for k, v in effects.items() if "vs" in v and v["vs"] == "viseme_sil"]
        if emo_fx or vis_fx:
            lines += ["Preset displacement on the prior-mean identity (evaluation region; mean / max vertex distance"
                      " to the neutral, resp. viseme_sil, preset; measured at export):", ""]
            lines += ["| preset | mean (mm) | max (mm) |", "|---|---|---|"]
            lines += [f"| {k} | {v['vs_ref_mean_mm']:.2f} | {v['vs_ref_max_mm']:.2f} |" for k, v in emo_fx + vis_fx]
            lines.append("")
    lines += [
        "## Export checks",
        "",
        f"- decoder.onnx: opset {conv.get('opset', OPSET)}, {conv.get('fp16_initializers', '?')} float16 initializers"
        f" ({conv.get('fp16_elements', 0) / 1e6:.2f} M weights) each followed by a Cast to float32,"
        f" {conv.get('fp32_initializers', '?')} small/reference tensors in float32 (reference mesh kept exact);"
        f" ONNX Runtime's constant folding leaves {fold.get('cast_nodes_after_ort_folding', '?')} of"
        f" {fold.get('cast_nodes', '?')} Casts and {fold.get('fp16_initializers_after_ort_folding', '?')} fp16"
        " tensors, i.e. inference runs in float32 on the rounded weights;",
        f"- fp16 weights vs the trained fp32 weights ({cmp.get('codes', '?')} codes: prior samples and presets):"
        f" max vertex error {cmp.get('torch_fp16_vs_fp32_max_vertex_mm', float('nan')):.4f} mm, mean"
        f" {cmp.get('torch_fp16_vs_fp32_mean_vertex_mm', float('nan')):.4f} mm;",
        f"- ONNX Runtime vs PyTorch with the same fp16-rounded weights: max abs error"
        f" {cmp.get('ort_vs_torch_fp16_weights_max_abs_mm', float('nan')):.2e} mm (vs the fp32 weights:"
        f" {cmp.get('ort_vs_torch_fp32_max_abs_mm', float('nan')):.2e} mm); at batch 1 (as the editor runs it)"
        f" {checks.get('parity', {}).get('ort_python_batch1_max_abs_mm', float('nan')):.2e} mm; the Rust parity test"
        " (`crates/mien-model/tests/gan_bundle.rs`, fixture `training/tests/fixtures/gan_reference.json`) allows"
        f" {checks.get('parity', {}).get('tolerance_mm', float('nan')):.0e} mm;",
        f"- ONNX Runtime decode, batch 1, {lat.get('threads', 1)} thread (Python, export machine, shared CPU):"
        f" median {lat.get('median_ms', float('nan')):.2f} ms;",
        "- files: " + ", ".join(f"{k} {v / 1048576:.2f} MiB" for k, v in sizes.items()) + ";",
        f"- template: the corpus template ({template.vertex_count} vertices, {len(template.triangles)} triangles,"
        f" evaluation region {template.eval_vertex_count} vertices, {len(template.landmarks)} landmarks)"
        + (", byte-identical to ict-mae's template.obj." if checks.get("template_identical_to_ict_mae") else "."),
        "",
        "## Limitations",
        "",
        "- Trained and evaluated on synthetic ICT faces only: the identity space is bounded by the 100 ICT identity"
        " modes and expressions by the 53 ICT blendshapes; no eyes, teeth or mouth interior (face area only).",
        f"- Short CPU training ({step} generator steps on 2 shared cores; the thesis trains 200 epochs on a GPU):"
        " compare the metrics above with ict-mae before relying on fine detail or rare label combinations.",
        "- A GAN has no encoder: this bundle cannot turn a heightmap or scan into codes (fit by optimisation).",
        "- Labels are classes without intensity: one code per emotion / viseme; intensity comes from the preset"
        " slider t (a scaled code is not a trained point, large t extrapolates) and the prior codes.",
        "- Decoupling is learned through the critic's classifiers, not enforced (see the decoupling scores above):"
        " moving one factor can change what the others show; the noise factor can carry identity or expression"
        " detail.",
        "- Identity presets are the fixed codes that training identities had in the identity phases; by ground truth"
        " they do not reproduce those corpus faces (\"Measured presets\", `gan.label_code_report`), and their codes"
        " are not ICT identity weights.",
        *[f"- {w}" for w in metric_weaknesses(metrics, run_dir=run_dir, step=step, rel=shown_path(metrics_path),
                                               row=metrics_row)],
        *[f"- {w}" for w in rc_weak],
        "- fp16 weights: the shipped graph differs from the trained fp32 generator by the error above.",
        *([f"- Every face lies in the rank-{checks.get('output_subspace_rank', '?')} principal subspace of the synthetic"
           " corpus' training faces: the model cannot make a face that subspace lacks."]
          if gcfg.get("output_subspace_tolerance_mm") is not None else []),
    ]
    return "\n".join(lines) + "\n"
