"""Does a label code make its class? The critic's answer next to the ground truth, for identity and expression.

    python -m mien_training.gan.label_code_report --checkpoint runs/gan/<run>[/checkpoint_step<k>.pt] ...
        [--gan-bundle ../assets/models/ict-gan [--card ../assets/models/ict-gan/MODEL_CARD.md]]
        [--out reports/gan_label_codes.md] [--threads 1]

In the identity (expression) phases of ``gan/train.py`` the generator gets the fixed label code
T^id[c] (T^exp[c]) with prior codes for the other factors and is asked, through the critic's class
head, to make class c: a train identity of 200, or one of 7 expressions; ``acc_fake_<factor>`` in a
run's ``metrics.jsonl`` is that head's top-1 accuracy on such faces. This report asks the same question
of the ground truth: every face is read out with the least-squares ICT model
(``evaluation.decoupling_ground_truth``) and given the nearest class centre in that factor's part of
the read-out, mm per vertex (``evaluation.nearest_label``): a train identity's ICT identity weights, or
the mean ICT expression weights of the train faces labelled with an expression class. Per checkpoint,
factor and kind of face:

* critic: top-1 accuracy, how many distinct classes it predicts, the share of its 5 most predicted
  classes, mean softmax probability of the target class;
* ground truth: nearest-class accuracy, median distance to the target class and to the nearest other
  class (mm);
* agreement: share of faces whose critic prediction is their ground-truth nearest class.

Kinds of face: the label codes with prior other codes (what the phases train); for identity also the
label codes with the neutral label codes T^exp[neutral], T^vis[sil] and noise 0 (the cleanest face of
identity c) and prior identity codes (no target: distance to the nearest train identity, i.e. how far
generated identities are from the ones the model was trained on). Floors: real labelled train faces
(the read-out's accuracy on data, and each checkpoint's critic on them) and real val/test faces (the
nearest train identity of an unseen identity). A shipped bundle (``--gan-bundle``) has no critic: its
rows are the ground truth of its presets (the label codes it ships: 6 identity and 7 emotion codes),
decoded through ONNX Runtime. Critic without instance noise, as in ``Trainer.evaluate``. Under a minute per checkpoint on one core.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from ..report_files import TRAINING_ROOT, update_card_section

__all__ = ["critic_summary", "measure_trainer", "label_report", "render", "main"]

DEFAULT_OUT = TRAINING_ROOT / "reports" / "gan_label_codes.md"

TOP_SHARE = 5  # the "share of the most predicted classes" counts this many classes


def critic_summary(logits: np.ndarray, targets: np.ndarray) -> dict:
    """Top-1 accuracy, distinct predicted classes, share of the ``TOP_SHARE`` most predicted classes and
    mean softmax probability of the target, of (n, k) logits against (n,) target classes."""
    logits = np.asarray(logits, np.float64)
    pred = logits.argmax(1)
    z = logits - logits.max(1, keepdims=True)
    p = np.exp(z) / np.exp(z).sum(1, keepdims=True)
    counts = np.bincount(pred, minlength=logits.shape[1])
    top = np.sort(counts)[::-1][:TOP_SHARE].sum()
    return {"accuracy": float((pred == targets).mean()), "distinct": int((counts > 0).sum()),
            "top_share": float(top / len(pred)), "p_target": float(p[np.arange(len(targets)), targets].mean()),
            "predicted": pred}


FACTORS = ("identity", "expression")      # the label-code factors this report judges
PER_CLASS = {"identity": 8, "expression": 200}   # faces per label code (200 x 8, 7 x 200)


class _Setup:
    """What every checkpoint of one report shares: the ICT read-out, the class centres (in the label
    order of the first checkpoint) and the real faces of the floor rows."""

    def __init__(self, *, real_faces: int, seed: int) -> None:
        from ..evaluation.data import load_eval_corpus
        from ..evaluation.decoupling_ground_truth import fit_readout
        from ..evaluation.nearest_label import part_metric

        self.corpus = c = load_eval_corpus()
        tr = np.nonzero(c.split == "train")[0]
        self.readout = r = fit_readout(c.vertices, tr, identity_weights=c.identity_weights[tr],
                                       expression_weights=c.expression_weights[tr], region=c.region)
        self.metric = {"identity": part_metric(r.modes, rows=slice(0, r.d_id), vertex_count=r.region),
                       "expression": part_metric(r.modes, rows=slice(r.d_id, None), vertex_count=r.region)}
        self.real_faces, self.seed = real_faces, seed
        self.names: dict[str, tuple[str, ...]] | None = None

    def bind(self, labels) -> list[dict]:
        """Fix the classes on the first checkpoint's labels and return the floor rows (real faces); later
        checkpoints must have the same classes (and get no floor rows)."""
        from ..evaluation.nearest_label import part_distances

        names = {f: tuple(labels.names[f]) for f in FACTORS}
        if self.names is not None:
            if names != self.names:
                raise ValueError("the checkpoints' label classes differ: one report compares one label set")
            return []
        c, self.names = self.corpus, names
        rng = np.random.default_rng(self.seed)
        first = {int(i): k for k, i in reversed(list(enumerate(c.identity)))}
        ti = np.asarray(labels.train_index)
        exp_lab = labels.expression[ti]
        empty = [n for k, n in enumerate(names["expression"]) if not (exp_lab == k).any()]
        if empty:
            raise ValueError(f"expression classes {empty} have no labelled train face: no ground-truth centre")
        self.centres = {
            "identity": c.identity_weights[[first[int(s)] for s in names["identity"]]],
            "expression": np.stack([c.expression_weights[ti[exp_lab == k]].mean(0)
                                    for k in range(len(names["expression"]))])}
        between = part_distances(self.centres["identity"], self.centres["identity"], metric=self.metric["identity"])
        self.between_mm = float(np.median(between[np.triu_indices(len(between), k=1)]))
        self.real, self.real_targets = {}, {}
        for f in FACTORS:
            lab = labels.of(f)[ti]
            idx = ti[(lab >= 0) & (lab < len(names[f]))]          # label-code classes (no critic-only ones)
            idx = np.sort(rng.choice(idx, size=min(self.real_faces, len(idx)), replace=False))
            self.real[f], self.real_targets[f] = idx, labels.of(f)[idx]
        held = np.nonzero(c.split != "train")[0]
        held = np.sort(rng.choice(held, size=min(self.real_faces, len(held)), replace=False))
        rows = [self.row(f, "corpus", logits=None, parts=self.parts(np.asarray(c.vertices[self.real[f]])),
                         targets=self.real_targets[f]) for f in FACTORS]
        rows.append(self.row("identity", "corpus, val/test (unseen identities)", logits=None,
                             parts=self.parts(np.asarray(c.vertices[held])), targets=None))
        return [{"checkpoint": "real train faces", "step": None, "rows": rows}]

    def parts(self, faces: np.ndarray) -> dict[str, np.ndarray]:
        w_id, w_exp = self.readout(faces)
        return {"identity": w_id, "expression": w_exp}

    def row(self, factor: str, kind: str, *, logits: np.ndarray | None, parts: dict[str, np.ndarray],
            targets: np.ndarray | None) -> dict:
        from ..evaluation.nearest_label import nearest_label

        w = parts[factor]
        ni = nearest_label(w, self.centres[factor], metric=self.metric[factor], targets=targets)
        row: dict = {"factor": factor, "kind": kind, "faces": int(len(w)), "nearest_mm": float(np.median(ni.distance_mm))}
        if targets is not None:
            row.update(gt_accuracy=float((ni.label == targets).mean()), own_mm=float(np.median(ni.own_mm)),
                       other_mm=float(np.median(ni.other_mm)))
            if factor == "expression":     # few classes: which of them the faces make, and how strongly
                row["gt_accuracy_by_class"] = {n: float((ni.label[targets == k] == k).mean())
                                               for k, n in enumerate(self.names[factor]) if (targets == k).any()}
                # the expression part's size: rms per vertex of the part, i.e. the distance to the neutral face
                size = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", w, self.metric[factor], w), 0.0))
                row["part_mm_by_class"] = {n: float(np.median(size[targets == k]))
                                           for k, n in enumerate(self.names[factor]) if (targets == k).any()}
        if logits is not None and targets is not None:
            cs = critic_summary(logits, targets)
            row["agreement"] = float((cs.pop("predicted") == ni.label).mean())
            row["critic"] = cs
        return row


@torch.no_grad()
def measure_trainer(tr, *, setup: _Setup, floors: list) -> dict:
    """The rows of one checkpoint (``Trainer`` with its networks loaded); appends the floor rows to
    ``floors`` on the first call."""
    from .labels import NEUTRAL_CODES

    floors += setup.bind(tr.data.labels)
    G, D, fixed, names = tr.G.eval(), tr.D.eval(), tr.fixed_codes, tr.data.labels.names
    g = torch.Generator().manual_seed(setup.seed)

    def logits_of(x: torch.Tensor, factor: str) -> np.ndarray:
        return D.critic(D.image(x), heads=(factor,))[0][factor].float().numpy()

    def run(codes: dict[str, torch.Tensor], *, factor: str | None) -> tuple[np.ndarray | None, dict]:
        lg, parts = [], []
        n = next(iter(codes.values())).shape[0]
        for s in range(0, n, 256):
            x = G(**{f: v[s:s + 256] for f, v in codes.items()})
            if factor is not None:
                lg.append(logits_of(x, factor))
            parts.append(setup.parts(x.numpy()))
        return (np.concatenate(lg) if factor else None), {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    rows = []
    for f in FACTORS:
        if f not in D.critic.heads:
            continue
        cls = torch.arange(fixed[f].shape[0]).repeat_interleave(PER_CLASS[f])
        n = cls.numel()
        labelled = {ff: torch.randn(n, d, generator=g) for ff, d in G.factor_dims.items()}
        labelled[f] = fixed[f][cls]
        kinds = [("label codes, prior other codes", labelled)]
        if f == "identity":
            neutral = {ff: torch.zeros_like(v) for ff, v in labelled.items()}    # noise 0
            neutral["identity"] = labelled["identity"]
            for e in ("expression", "viseme"):
                neutral[e] = fixed[e][list(names[e]).index(NEUTRAL_CODES[e])].expand(n, -1)
            kinds.append(("label codes, neutral label codes", neutral))
        for kind, codes in kinds:
            lg, parts = run(codes, factor=f)
            rows.append(setup.row(f, kind, logits=lg, parts=parts, targets=cls.numpy()))
        if f == "identity":
            _, parts = run({ff: torch.randn(n, d, generator=g) for ff, d in G.factor_dims.items()}, factor=None)
            rows.append(setup.row(f, "prior identity codes", logits=None, parts=parts, targets=None))
    on_real = {}
    for f in FACTORS:
        if f not in D.critic.heads:
            continue
        idx = setup.real[f]
        lg = np.concatenate([logits_of(torch.from_numpy(np.ascontiguousarray(
            setup.corpus.vertices[idx[s:s + 256]], dtype=np.float32)), f) for s in range(0, len(idx), 256)])
        on_real[f] = critic_summary(lg, setup.real_targets[f])
        on_real[f].pop("predicted")
    print("; ".join(f"{r['factor']} {r['kind']}: critic {r['critic']['accuracy']:.3f}, GT {r['gt_accuracy']:.3f}"
                    for r in rows if "critic" in r), flush=True)
    return {"rows": rows, "critic_on_real_train": on_real}


PRESET_FACES = 200   # faces per bundle preset


def measure_bundle(model, *, setup: _Setup) -> list[dict]:
    """GT rows of a shipped bundle (no critic): its identity presets (``identity_<label>``) and emotion
    presets (named by the expression classes) with prior other codes, and the identity presets with the
    ``neutral`` + ``viseme_sil`` presets and noise 0."""
    from ..evaluation.face_models import decode_numpy
    from .code_leakage_report import neutral_label_codes

    presets = {p["name"]: p for p in model.presets}
    g = torch.Generator().manual_seed(setup.seed)
    wanted = {"identity": {f"identity_{n}": k for k, n in enumerate(setup.names["identity"])},
              "expression": {n: k for k, n in enumerate(setup.names["expression"])}}
    rows = []
    for f in FACTORS:
        have = [(name, k) for name, k in wanted[f].items() if presets.get(name, {}).get("factor") == f]
        if not have:
            continue
        code = torch.from_numpy(np.stack([np.asarray(presets[name]["code"], np.float32) for name, _ in have]))
        pick = torch.arange(len(have)).repeat_interleave(PRESET_FACES)
        targets = np.asarray([k for _, k in have])[pick.numpy()]
        codes = {ff: v.float() for ff, v in model.sample_codes(len(pick), generator=g).items()}
        codes[f] = code[pick]
        kinds = [(f"{len(have)} presets, prior other codes", codes)]
        nc = neutral_label_codes(model) if f == "identity" else None
        if nc is not None:
            neutral = {ff: torch.zeros_like(v) for ff, v in codes.items()}
            neutral["identity"] = codes["identity"]
            neutral["expression"], neutral["viseme"] = (torch.from_numpy(x).expand(len(pick), -1) for x in nc[:2])
            kinds.append((f"{len(have)} presets, neutral + viseme_sil presets", neutral))
        for kind, c in kinds:
            faces = decode_numpy(model, c, vertex_count=setup.readout.region)
            rows.append(setup.row(f, kind, logits=None, parts=setup.parts(faces), targets=targets))
    return rows


def label_report(checkpoints: list[Path], *, bundles: tuple[Path, ...] = (), threads: int = 1,
                 real_faces: int = 1600, seed: int = 0) -> dict:
    """The report's data (``render``): the floor rows, the bundles' rows, then one entry per checkpoint.
    With bundles the classes are the default label config's (``GanConfig().labels``), otherwise the first
    checkpoint's."""
    from ..evaluation.face_models import load_gan_bundle
    from ..report_files import shown_path
    from .config import GanConfig
    from .train import load_training_data
    from .trainer_reports import measure_checkpoints

    torch.set_num_threads(threads)
    setup = _Setup(real_faces=real_faces, seed=seed)
    floors: list[dict] = []
    if bundles:
        floors += setup.bind(load_training_data(config=GanConfig()).labels)
    for b in bundles:
        m = load_gan_bundle(b, name=shown_path(b), threads=threads)
        floors.append({"checkpoint": f"bundle `{shown_path(b)}`", "step": None, "rows": measure_bundle(m, setup=setup)})
    rows = measure_checkpoints(checkpoints, threads=threads,
                               measure=lambda tr: measure_trainer(tr, setup=setup, floors=floors))
    return {"models": floors + rows, "per_class": PER_CLASS,
            "classes": {f: len(v) for f, v in (setup.names or {}).items()}, "seed": seed,
            "corpus": setup.corpus.key, "between_identities_mm": getattr(setup, "between_mm", None)}


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f}"


def _mm(x) -> str:
    return "–" if x is None else f"{x:.2f}"


def render(d: dict, *, command: str) -> str:
    k, pc = d["classes"], d["per_class"]
    L = ["# Does a label code make its class? (critic and ground truth)\n",
         f"Generated by `{command}` (run from `training/`), finished {d['finished']}, {d['threads']} torch "
         f"thread(s), corpus `{d['corpus']}`. Label codes: " + ", ".join(
             f"{k[f]} {f} classes × {pc[f]} faces (chance {_pct(1 / k[f])}%)" for f in k) + ". Critic: the "
         "checkpoint's class head of that factor without instance noise (top-1 accuracy, distinct predicted "
         f"classes, share of its {TOP_SHARE} most predicted classes, mean softmax probability of the target). "
         "Ground truth (GT): each face's ICT weights by the least-squares read-out, nearest class centre by the rms "
         "per vertex of the difference of that factor's part (`evaluation.nearest_label`; identity: the train "
         "identity's ICT identity weights; expression: the mean ICT expression weights of the train faces with "
         "that label); medians in mm (two distinct train identities: median "
         f"{_mm(d.get('between_identities_mm'))} mm apart). Agreement: the critic's prediction is the GT nearest "
         "class.\n",
         "| model | factor: faces | count | critic acc % | distinct | top-5 share % | p(target) | GT acc % | "
         "to target mm | to nearest other mm | to nearest mm | agreement % |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in d["models"]:
        name = f"`{m['checkpoint']}` ({m['step']})" if m["step"] is not None else m["checkpoint"]
        for r in m["rows"]:
            c = r.get("critic", {})
            L.append(f"| {name} | {r['factor']}: {r['kind']} | {r['faces']} | {_pct(c.get('accuracy'))} | "
                     f"{c.get('distinct', '–')} | {_pct(c.get('top_share'))} | {_mm(c.get('p_target'))} | "
                     f"{_pct(r.get('gt_accuracy'))} | {_mm(r.get('own_mm'))} | {_mm(r.get('other_mm'))} | "
                     f"{_mm(r['nearest_mm'])} | {_pct(r.get('agreement'))} |")
    by_class = [(m, r) for m in d["models"] for r in m["rows"] if r.get("gt_accuracy_by_class")]
    if by_class:
        names = list(by_class[0][1]["gt_accuracy_by_class"])
        L += ["", "GT accuracy % per expression class (the faces of one label code or preset):", "",
              "| model | faces | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
        for m, r in by_class:
            name = f"`{m['checkpoint']}` ({m['step']})" if m["step"] is not None else m["checkpoint"]
            L.append(f"| {name} | {r['kind']} | " + " | ".join(
                _pct(r["gt_accuracy_by_class"].get(n)) for n in names) + " |")
    sized = [(m, r) for m in d["models"] for r in m["rows"] if r.get("part_mm_by_class")]
    if sized:
        names = list(sized[0][1]["part_mm_by_class"])
        L += ["", "Median size of the expression part, mm rms per vertex (distance from the neutral face in the "
              "read-out; the real faces' row is what each class looks like in the data):", "",
              "| model | faces | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
        for m, r in sized:
            name = f"`{m['checkpoint']}` ({m['step']})" if m["step"] is not None else m["checkpoint"]
            L.append(f"| {name} | {r['kind']} | " + " | ".join(_mm(r["part_mm_by_class"].get(n)) for n in names) + " |")
    crit = [m for m in d["models"] if m.get("critic_on_real_train")]
    if crit:
        fs = [f for f in FACTORS if any(f in m["critic_on_real_train"] for m in crit)]
        L += ["", "The same critics on the real labelled train faces of the first rows (accuracy %, p(target)):", "",
              "| model | " + " | ".join(fs) + " |", "|---|" + "---|" * len(fs)]
        for m in crit:
            cr = m["critic_on_real_train"]
            L.append(f"| `{m['checkpoint']}` ({m['step']}) | " + " | ".join(
                f"{_pct(cr[f]['accuracy'])}, {cr[f]['p_target']:.2f}" if f in cr else "–" for f in fs) + " |")
    return "\n".join(L) + "\n"


CARD_BEGIN = "<!-- label_code_report: begin -->"
CARD_END = "<!-- label_code_report: end -->"


def card_section(d: dict, *, command: str, report: str = "training/reports/gan_label_codes.md") -> str:
    """The model card's "Measured presets (ground truth)" section: the first bundle's rows of ``d``
    (``report``: the report file it names)."""
    bundle = next((m for m in d["models"] if m["checkpoint"].startswith("bundle")), None)
    if bundle is None:
        raise ValueError("the report has no bundle rows (run without --gan-bundle?)")
    rows = {(r["factor"], "neutral" in r["kind"]): r for r in bundle["rows"]}
    k = d["classes"]
    L = [CARD_BEGIN, "## Measured presets (ground truth)", "",
         f"Measured on this bundle (decoder.onnx through ONNX Runtime) by `{command}` (run from `training/`; "
         f"`{report}`), finished {d['finished']}. Each preset is decoded with "
         f"{PRESET_FACES} random prior codes for the other factors; every face is read out with the least-squares "
         "ICT model and given the nearest class: the emotion whose labelled training faces have the nearest mean "
         "ICT expression weights, the training identity with the nearest ICT identity weights (distances: rms "
         "per vertex of the part, mm). The critic that trained these presets scores its own label codes far "
         "higher (`training/reports/gan_label_codes.md`, training checkpoints).", ""]
    e = rows.get(("expression", False))
    if e:
        per = ", ".join(f"{n} {_pct(v)}%" for n, v in e["gt_accuracy_by_class"].items())
        L.append(f"- emotion presets: the face's nearest emotion is the preset's on {_pct(e['gt_accuracy'])}% of "
                 f"the faces (chance {_pct(1 / k['expression'])}%): {per};")
    for neutral in (False, True):
        r = rows.get(("identity", neutral))
        if r:
            how = "with the `neutral` and `viseme_sil` presets and noise 0" if neutral else "with prior other codes"
            L.append(f"- identity presets {how}: nearest training identity = the preset's own on "
                     f"{_pct(r['gt_accuracy'])}% of the faces (chance {_pct(1 / k['identity'])}%); a median "
                     f"{_mm(r['own_mm'])} mm from it and {_mm(r['other_mm'])} mm from the nearest other training "
                     f"identity (two training identities are a median {_mm(d.get('between_identities_mm'))} mm "
                     "apart);")
    L.append("- so an identity preset is the fixed code that identity had in training, not a reproduction of that "
             "corpus face, and an emotion preset makes its emotion only part of the time.")
    L.append(CARD_END)
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    from ..report_files import shown_path
    from .trainer_reports import checkpoint_arguments, write_checkpoint_report

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    checkpoint_arguments(ap, default_out=DEFAULT_OUT, required=False)
    ap.add_argument("--gan-bundle", type=Path, action="append", default=[],
                    help="a shipped GAN bundle: ground truth of its identity and emotion presets (repeatable)")
    ap.add_argument("--card", type=Path, default=None,
                    help="model card (MODEL_CARD.md) of the first --gan-bundle to write the measured section into")
    a = ap.parse_args(argv)
    if a.card is not None and not a.gan_bundle:
        ap.error("--card needs --gan-bundle")
    if not a.checkpoint and not a.gan_bundle:
        ap.error("give at least one --checkpoint or --gan-bundle")
    d = label_report(a.checkpoint, bundles=tuple(a.gan_bundle), threads=a.threads)
    r = write_checkpoint_report(module="mien_training.gan.label_code_report", args=a, default_out=DEFAULT_OUT,
                                options=tuple(("gan-bundle", b, None) for b in a.gan_bundle), fields=d,
                                render=lambda res: render(res, command=res["command"]))
    if a.card is not None:
        update_card_section(a.card, card_section(r, command=r["command"], report=shown_path(a.out)),
                            begin=CARD_BEGIN, end=CARD_END)
        print(f"wrote the measured section of {a.card}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
