"""gan.expression_head_report: what the critic's expression head calls neutral (tiny synthetic GAN)."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from test_gan_model import _neutral_data, _tiny_config
from mien_training.evaluation.decoupling_ground_truth import fit_readout
from mien_training.gan.expression_head_report import corpus_groups, head_at_label_codes, head_on_corpus, render
from mien_training.gan.train import Trainer


def _setup():
    torch.set_num_threads(1)
    data = _neutral_data()
    tr = Trainer(config=_tiny_config(), data=data)
    tr.train_step()
    n, nv = data.vertices.shape[:2]
    rng = np.random.default_rng(0)
    readout = fit_readout(data.vertices, np.arange(n), identity_weights=rng.normal(size=(n, 3)),
                          expression_weights=rng.normal(size=(n, 2)), region=nv)
    return tr, readout


def test_groups_are_held_out_and_split_by_kind():
    split = np.array(["train", "val", "test", "val", "test", "val"])
    emotion = np.array([0, 0, 3, 2, -1, -1])
    intensity = np.array([0, 0, 4, 1, 0, 0])
    kind = np.array(["tensor", "tensor", "tensor", "tensor", "viseme", "mixture"])
    g = corpus_groups(split=split, emotion=emotion, intensity=intensity, kind=kind)
    assert list(g) == ["neutral (emotion 0)", "emotion, intensity >= 3", "emotion, intensity 1-2",
                       "unlabelled kind mixture", "unlabelled kind viseme"]
    assert [np.nonzero(m)[0].tolist() for m in g.values()] == [[1], [2], [3], [5], [4]]


def test_rows_at_label_codes_and_on_the_corpus():
    tr, readout = _setup()
    rows = head_at_label_codes(tr, readout, per_class=12)
    names = tr.data.labels.names["expression"]
    assert [r.faces.split("]")[0] for r in rows] == [f"G at T^exp[{c}" for c in names]
    assert all(r.count == 12 and r.expression_part_mm > 0 for r in rows)
    assert rows[0].own_class_percent == rows[0].neutral_percent     # class 0 is neutral
    assert all(0 <= v <= 100 for r in rows for v in (r.neutral_percent, r.silence_percent, r.own_class_percent))
    assert all(r.both_percent <= min(r.neutral_percent, r.silence_percent) for r in rows)
    lab = tr.data.labels
    corpus = SimpleNamespace(split=lab.split, vertices=tr.data.vertices,
                             emotion=np.where(lab.expression >= 0, lab.expression, -1),
                             intensity=np.where(lab.expression > 0, 3, 0),
                             kind=np.where(lab.expression >= 0, "tensor", "mixture"))
    crow = head_on_corpus(tr, corpus, readout, per_group=4)
    held = lab.split != "train"
    assert sum(r.count for r in crow) == sum(min(4, int(m.sum())) for m in corpus_groups(
        split=lab.split, emotion=corpus.emotion, intensity=corpus.intensity, kind=corpus.kind).values())
    assert all(r.own_class_percent is None for r in crow) and held.any()
    md = render({"command": "c", "finished": "now", "threads": 1, "corpus": "synthetic",
                 "checkpoints": [{"checkpoint": "x.pt", "step": 1,
                                  "rows": [dataclasses.asdict(r) for r in crow + rows]}]})
    assert md.count("\n| G at T^exp[") == len(names)
    assert f"| {rows[0].faces} | 12 | {rows[0].expression_part_mm:.2f} |" in md


def test_expression_part_is_the_readout_of_the_faces():
    tr, readout = _setup()
    from mien_training.gan.expression_head_report import _expression_mm
    faces = tr.data.vertices[:5]
    _, we = readout(faces)
    b = readout.modes[readout.d_id:]
    direct = np.sqrt(((we @ b).reshape(5, -1, 3) ** 2).sum(-1).mean(-1))
    assert _expression_mm(readout, faces) == pytest.approx(direct)


def test_other_column_only_with_a_critic_only_class():
    tr, readout = _setup()
    assert all(r.other_percent is None for r in head_at_label_codes(tr, readout, per_class=4))
    d = tr.data
    lab = d.labels
    expr = np.where((lab.expression < 0) & (np.arange(lab.expression.size) % 2 == 1), 7, lab.expression)
    d = dataclasses.replace(d, labels=dataclasses.replace(lab, expression=expr, critic_only={"expression": ("other",)}))
    tr2 = Trainer(config=_tiny_config(), data=d)
    tr2.train_step()
    rows = head_at_label_codes(tr2, readout, per_class=16)
    assert all(r.other_percent is not None and r.neutral_percent + r.other_percent <= 100 + 1e-9 for r in rows)
    md = render({"command": "c", "finished": "now", "threads": 1, "corpus": "synthetic",
                 "checkpoints": [{"checkpoint": "x.pt", "step": 1, "rows": [dataclasses.asdict(r) for r in rows]}]})
    assert f"| {rows[0].own_class_percent:.1f} | {rows[0].other_percent:.1f} |" in md
