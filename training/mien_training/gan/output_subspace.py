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

Shapes/units: faces (N, n_v, 3) float mm (a memmap is fine); U (3 n_v, K) float32.

CLI (run from ``training/``): project a GAN bundle and write the projected bundle, the Rust parity
fixture and a report::

    python -m mien_training.gan.output_subspace --bundle ../assets/models/ict-gan --out runs/bundles/ict-gan-subspace
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import shlex
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from .generator import fold_output_projection

__all__ = ["OutputSubspaceConfig", "OutputSubspace", "fit_output_subspace", "project_faces", "subspace_residual_rms",
           "project_generator", "project_bundle", "main"]

CARD_SECTION = "## Output subspace projection"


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


# ---- the bundle command --------------------------------------------------------------------------------

def _card_section(*, source: str, sub: OutputSubspace, before: dict, after: dict, checks: dict,
                  command: str, in_place: bool = False) -> list[str]:
    cmp = checks["compare"]
    ranks = ", ".join(f"{k}: {v:.3f}" for k, v in sub.val_rms_by_rank.items())
    return [
        CARD_SECTION, "",
        ("The generator of this bundle is the generator this folder held before (its previous export, kept in the "
         "repository's history)" if in_place else f"The generator of this bundle is the generator of `{source}`")
        + " with its faces projected onto the principal "
        f"subspace of the corpus' {sub.training_faces} training faces (`training/mien_training/gan/output_subspace.py`, "
        "ours, not in the thesis): P(x) = mu + U U^T (x - mu), folded into the last linear layer, so the graph, the "
        "inputs, the presets and the runtime are unchanged. Made by "
        f"`{command}` (run from `training/`).", "",
        f"- rank {sub.rank}: the smallest whose projection reconstructs the {sub.validation_faces} validation faces "
        f"to <= 0.1 mm rms ({sub.val_rms_mm:.3f} mm; training faces {sub.train_rms_mm:.3f} mm; "
        f"{100 * sub.variance_fraction:.4f}% of the training variance). Validation rms by rank (mm): {ranks};",
        f"- the source generator's prior samples lie {before['residual_rms_mm']:.2f} mm rms (evaluation region, "
        f"{before['samples']} samples) outside that subspace; after the projection {after['residual_rms_mm']:.4f} mm "
        "(what fp16 rounding of the folded weights puts back);",
        f"- the projection moves each prior sample by {after['moved_rms_mm']:.2f} mm rms; the emotion and viseme "
        "presets keep their codes (their faces change by the same projection);",
        f"- ONNX Runtime vs PyTorch (fp16-rounded folded weights): {cmp['ort_vs_torch_fp16_weights_max_abs_mm']:.1e} mm "
        f"max; fp16 vs float32 folded weights: {cmp['torch_fp16_vs_fp32_max_vertex_mm']:.4f} mm max vertex distance "
        f"({cmp['codes']} codes); Casts left after ONNX Runtime's folding: "
        f"{checks['cast_folding']['cast_nodes_after_ort_folding']}"
        + (f"; the Rust parity test (`crates/mien-model/tests/gan_bundle.rs`, fixture `{checks['parity']['path']}`, "
           f"{checks['parity']['cases']} cases) allows {checks['parity']['tolerance_mm']:.1e} mm (ONNX Runtime at batch 1: "
           f"{checks['parity']['ort_python_batch1_max_abs_mm']:.1e} mm)" if "parity" in checks else "") + ".", "",
        "The export checks below are those of the source bundle's export (before the projection).", "",
    ]


def _replace_section(card: str, heading: str, lines: list[str] | None, *, before: str | None = None) -> str:
    """``card`` with the section ``heading`` (up to the next ``## ``) replaced by ``lines``; a missing section
    is inserted before the heading ``before`` (or appended)."""
    parts = card.split("\n")
    start = next((i for i, ln in enumerate(parts) if ln.strip() == heading), None)
    new = lines if lines is not None else []
    if start is not None:
        end = next((i for i in range(start + 1, len(parts)) if parts[i].startswith("## ")), len(parts))
        parts = parts[:start] + new + parts[end:]
    else:
        at = next((i for i, ln in enumerate(parts) if before and ln.strip() == before), len(parts))
        parts = parts[:at] + new + parts[at:]
    return "\n".join(parts)


def _source_run_checks(card: str) -> list[str]:
    """The source card's quick checks of its training run (they describe the generator before the projection),
    up to its preset-displacement table, which is re-measured."""
    parts = card.split("\n")
    start = next((i for i, ln in enumerate(parts) if ln.startswith("Quick checks of the training run")), None)
    if start is None:
        return []
    end = next((i for i in range(start, len(parts)) if parts[i].startswith("Preset displacement")
                or parts[i].startswith("## ")), len(parts))
    body = parts[start:end]
    body[0] = "Of the source generator, before the projection: " + body[0][0].lower() + body[0][1:]
    return body


def _preset_effect_lines(effects: dict) -> list[str]:
    rows = [(k, v) for k, v in effects.items() if v.get("vs") in ("neutral", "viseme_sil")]
    if not rows:
        return []
    return ["Preset displacement on the prior-mean identity (evaluation region; mean / max vertex distance to the"
            " neutral, resp. viseme_sil, preset; measured on this bundle's generator):", "",
            "| preset | mean (mm) | max (mm) |", "|---|---|---|",
            *[f"| {k} | {v['vs_ref_mean_mm']:.2f} | {v['vs_ref_max_mm']:.2f} |" for k, v in rows], ""]


def _limitations(card: str, *, weak: list[str], rank: int) -> str:
    """The card's limitations for the projected bundle: the metric bullet from the new evaluation, the
    figures of the source's training run marked as such, and what the projection itself limits."""
    parts = card.split("\n")
    start = next((i for i, ln in enumerate(parts) if ln.strip() == "## Limitations"), None)
    if start is None:
        return card
    end = next((i for i in range(start + 1, len(parts)) if parts[i].startswith("## ")), len(parts))
    out = []
    for ln in parts[start:end]:
        if ln.startswith("- At ") or ln.startswith("- This GAN is behind"):
            out += [f"- {w}" for w in weak]
            continue
        if ln.startswith("- Samples lie farther") or ln.startswith("- Emotion presets do not look"):
            ln = ln + " (measured on the source generator, before the output subspace projection)"
        out.append(ln)
    while out and not out[-1].strip():
        out.pop()
    out += [f"- Every face lies in the rank-{rank} principal subspace of the synthetic corpus' training faces (output"
            " subspace projection): the model cannot make a face that subspace lacks, and the projection was applied"
            " after training (the critic never saw the projected generator).", ""]
    return "\n".join(parts[:start] + out + parts[end:])


def project_bundle(*, bundle: Path, out: Path, config: OutputSubspaceConfig = OutputSubspaceConfig(),
                   fixture: Path | None = None, metrics_path: Path | None = None, metrics_row: str | None = None,
                   samples: int = 300, command: str = "", log=print) -> dict:
    """Project the generator of the GAN bundle ``bundle`` and write the bundle ``out`` (may be ``bundle``).

    Writes ``decoder.onnx`` (same graph, folded fp16 weights), copies the manifest and template, adds the
    card section :data:`CARD_SECTION` (and, with ``metrics_path``, the measured-metrics section for the
    row ``metrics_row`` of that ``evaluate_gan`` JSON), and, with ``fixture``, the Rust parity fixture.
    Returns the figures (also what the card states)."""
    from ..evaluation.data import load_eval_corpus
    from ..export.bundle import MAX_FILE_BYTES
    from ..export.gan_bundle import (FACTORS, _metric_weaknesses, _metrics_section, _rel, compare_outputs,
                                     export_generator, load_bundle_generator, ort_cast_folding, parity_cases,
                                     preset_effects, round_generator_fp16, sample_prior, write_parity_fixture)

    t0 = time.time()
    src = load_bundle_generator(bundle)
    card = (bundle / "MODEL_CARD.md").read_text()
    if CARD_SECTION in card:
        raise ValueError(f"{bundle} is already projected ({CARD_SECTION!r} in its card): project its source instead")
    metrics = None
    if metrics_path is not None:        # checked before anything is written (the bundle may be projected in place)
        metrics = json.loads(metrics_path.read_text())
        if metrics_row not in (metrics.get("results") or {}):
            raise ValueError(f"{metrics_path} has no row {metrics_row!r}")
    corpus = load_eval_corpus()
    tr, va = np.nonzero(corpus.split == "train")[0], np.nonzero(corpus.split == "val")[0]
    g0 = src.generator
    if corpus.vertices.shape[1] != g0.reference.shape[0]:
        raise ValueError(f"corpus has {corpus.vertices.shape[1]} vertices, the bundle's generator {g0.reference.shape[0]}")
    train = np.asarray(corpus.vertices[tr], np.float32)
    val = np.asarray(corpus.vertices[va], np.float32)
    sub = fit_output_subspace(train, val, config=config)
    del train
    log(f"subspace rank {sub.rank}: validation rms {sub.val_rms_mm:.3f} mm ({time.time() - t0:.0f}s)")
    g32 = project_generator(g0, sub)
    n = int(g0.reference.shape[0])
    g16, _ = round_generator_fp16(generator=g32, n_vertices=n)
    codes = sample_prior(priors=src.priors, count=samples, seed=0)
    with torch.no_grad():
        t = [torch.as_tensor(codes[f]) for f in FACTORS]
        x0, x16 = g0(*t), g16(*t)
    region = corpus.region
    before = {"residual_rms_mm": subspace_residual_rms(x0, sub, region=region), "samples": samples}
    after = {"residual_rms_mm": subspace_residual_rms(x16, sub, region=region), "samples": samples,
             "moved_rms_mm": float((x16 - x0)[:, :region].pow(2).sum(-1).mean().sqrt())}
    out.mkdir(parents=True, exist_ok=True)
    if out.resolve() != bundle.resolve():
        for f in ("manifest.json", "template.obj"):
            shutil.copyfile(bundle / f, out / f)
    dims = {f: int(g0.factor_dims[f]) for f in FACTORS}
    tmp = out / "decoder.onnx.tmp"
    conv = export_generator(generator=g16, path=tmp, factor_dims=dims, n_vertices=n)
    if conv["bytes"] >= MAX_FILE_BYTES:
        tmp.unlink()
        raise ValueError(f"the projected decoder.onnx would be {conv['bytes']} bytes (limit {MAX_FILE_BYTES})")
    tmp.replace(out / "decoder.onnx")
    check_codes = sample_prior(priors=src.priors, count=256, seed=1)
    checks = {"conversion": conv,
              "compare": compare_outputs(path=out / "decoder.onnx", generator16=g16, generator32=g32, codes=check_codes),
              "cast_folding": ort_cast_folding(out / "decoder.onnx")}
    effects = preset_effects(generator=g16, priors=src.priors, presets=src.presets, region=region)
    fx = None
    if fixture is not None:
        cases = parity_cases(priors=src.priors, presets=src.presets)
        fx = write_parity_fixture(path=fixture, bundle=out, generator16=g16, generator32=g32, cases=cases,
                                  bundle_label=_rel(out))
        checks["parity"] = fx
    shown = command or "python -m mien_training.gan.output_subspace"
    in_place = out.resolve() == bundle.resolve()
    card = _replace_section(card, CARD_SECTION, _card_section(source=_rel(bundle), sub=sub, before=before, after=after,
                                                             checks=checks, command=shown, in_place=in_place),
                            before="## Measured metrics")
    if metrics is not None:
        lines = ["## Measured metrics", "", *_metrics_section(metrics, metrics_path, row=metrics_row, bundle_dir=out),
                 *_source_run_checks(card), *_preset_effect_lines(effects)]
        card = _replace_section(card, "## Measured metrics", lines)
        card = _limitations(card, weak=_metric_weaknesses(metrics, run_dir=None, step=None, rel=_rel(metrics_path),
                                                          row=metrics_row), rank=sub.rank)
    (out / "MODEL_CARD.md").write_text(card)
    sha = hashlib.sha256((out / "decoder.onnx").read_bytes()).hexdigest()
    return {"command": shown, "generated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "source": _rel(bundle), "out": _rel(out), "corpus_cache_key": corpus.key,
            "subspace": {"rank": sub.rank, "tolerance_mm": config.tolerance_mm, "val_rms_mm": sub.val_rms_mm,
                         "train_rms_mm": sub.train_rms_mm, "variance_fraction": sub.variance_fraction,
                         "val_rms_by_rank": sub.val_rms_by_rank, "training_faces": sub.training_faces,
                         "validation_faces": sub.validation_faces},
            "before": before, "after": after, "checks": checks, "preset_effects": effects, "fixture": fx,
            "decoder_sha256": sha,
            "metrics_source": _rel(metrics_path) if metrics_path is not None else None, "metrics_row": metrics_row,
            "seconds": round(time.time() - t0, 1)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bundle", type=Path, required=True, help="source GAN bundle (not already projected)")
    p.add_argument("--out", type=Path, required=True, help="bundle to write (may be --bundle)")
    p.add_argument("--tolerance-mm", type=float, default=OutputSubspaceConfig().tolerance_mm)
    p.add_argument("--fixture", type=Path, help="write the Rust parity fixture here (tests/fixtures/gan_reference.json)")
    p.add_argument("--metrics", type=Path, help="evaluate_gan JSON whose row --metrics-row the card's metrics show")
    p.add_argument("--metrics-row", help="the evaluate_gan row of this bundle")
    p.add_argument("--report", type=Path, help="write the figures as JSON here")
    args = list(argv) if argv is not None else sys.argv[1:]
    a = p.parse_args(args)
    if not a.tolerance_mm > 0:
        p.error("--tolerance-mm must be > 0")
    if (a.metrics is None) != (a.metrics_row is None):
        p.error("--metrics and --metrics-row go together")
    try:
        r = project_bundle(bundle=a.bundle, out=a.out, config=OutputSubspaceConfig(tolerance_mm=a.tolerance_mm),
                           fixture=a.fixture, metrics_path=a.metrics, metrics_row=a.metrics_row,
                           command="python -m mien_training.gan.output_subspace " + shlex.join(args))
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if a.report is not None:
        a.report.parent.mkdir(parents=True, exist_ok=True)
        a.report.write_text(json.dumps(r, indent=2, default=float) + "\n")
    print(f"wrote {a.out}: rank {r['subspace']['rank']}, residual {r['before']['residual_rms_mm']:.2f} -> "
          f"{r['after']['residual_rms_mm']:.3f} mm, moved {r['after']['moved_rms_mm']:.2f} mm ({r['seconds']:.0f}s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
