"""Ground-truth nearest class (evaluation/nearest_label.py) and the label code report's summaries."""

import numpy as np
import pytest

from mien_training.evaluation.nearest_label import nearest_label, part_distances, part_metric


def _modes(rng, d_id=4, d_exp=2, v=10):
    return rng.normal(size=(d_id + d_exp, 3 * v)), d_id, v


def test_distance_is_the_rms_per_vertex_of_the_part_difference():
    rng = np.random.default_rng(0)
    modes, d_id, v = _modes(rng)
    for rows in (slice(0, d_id), slice(d_id, None)):
        m = part_metric(modes, rows=rows, vertex_count=v)
        d = m.shape[0]
        w, c = rng.normal(size=(5, d)), rng.normal(size=(3, d))
        dist = part_distances(w, c, metric=m)
        for i in range(5):
            for k in range(3):
                diff = ((w[i] - c[k]) @ modes[rows]).reshape(v, 3)
                assert dist[i, k] == pytest.approx(np.sqrt((diff ** 2).sum(1).mean()), rel=1e-9)
        assert np.allclose(part_distances(c, c, metric=m).diagonal(), 0.0, atol=1e-6)
    with pytest.raises(ValueError):
        part_metric(modes, rows=slice(0, d_id), vertex_count=v + 1)


def test_nearest_label_recovers_the_class_of_perturbed_faces():
    rng = np.random.default_rng(1)
    modes, d_id, v = _modes(rng, d_id=6)
    m = part_metric(modes, rows=slice(0, d_id), vertex_count=v)
    centres = 3.0 * rng.normal(size=(20, d_id))
    t = rng.integers(0, 20, size=200)
    w = centres[t] + 0.05 * rng.normal(size=(200, d_id))
    ni = nearest_label(w, centres, metric=m, targets=t)
    assert (ni.label == t).all()
    assert (ni.own_mm == ni.distance_mm).all() and (ni.other_mm > ni.own_mm).all()
    nw = nearest_label(w, centres, metric=m, targets=(t + 1) % 20)   # every face meant as another class
    assert (nw.own_mm > nw.other_mm).all()


def test_critic_summary_counts_accuracy_collapse_and_target_probability():
    from mien_training.gan.label_code_report import critic_summary

    targets = np.arange(10)
    logits = np.full((10, 12), -10.0)          # 12 outputs: 10 classes + 2 never targets (critic-only)
    logits[np.arange(10), 0] = 10.0            # every face called class 0
    logits[3, 3] = 20.0                        # ... but face 3, called its own class
    s = critic_summary(logits, targets)
    assert s["accuracy"] == pytest.approx(0.2)  # faces 0 and 3
    assert s["distinct"] == 2 and s["top_share"] == pytest.approx(1.0)
    assert 0.0 < s["p_target"] < 0.25


def test_render_has_one_line_per_factor_and_kind_of_face():
    from mien_training.gan.label_code_report import render

    row = {"factor": "identity", "kind": "label codes, prior other codes", "faces": 1600, "nearest_mm": 4.23,
           "gt_accuracy": 0.017, "own_mm": 9.02, "other_mm": 4.24, "agreement": 0.049,
           "critic": {"accuracy": 0.249, "distinct": 145, "top_share": 0.156, "p_target": 0.23}}
    exp = {**row, "factor": "expression", "faces": 1400, "gt_accuracy": 0.5,
           "gt_accuracy_by_class": {"neutral": 0.9, "happiness": 0.1},
           "part_mm_by_class": {"neutral": 5.79, "happiness": 11.38}}
    d = {"models": [{"checkpoint": "real train faces", "step": None,
                     "rows": [{"factor": "identity", "kind": "corpus", "faces": 1600, "nearest_mm": 0.29,
                               "gt_accuracy": 1.0, "own_mm": 0.29, "other_mm": 4.33}]},
                    {"checkpoint": "training/runs/gan/x/checkpoint_step5000.pt", "step": 5000, "rows": [row, exp],
                     "critic_on_real_train": {"identity": {"accuracy": 0.999, "distinct": 199, "top_share": 0.03,
                                                           "p_target": 1.0}}}],
         "per_class": {"identity": 8, "expression": 200}, "classes": {"identity": 200, "expression": 7}, "seed": 0,
         "corpus": "c", "between_identities_mm": 16.2, "threads": 1, "finished": "2026-12-18 16:00:00 UTC"}
    md = render(d, command="python -m mien_training.gan.label_code_report --checkpoint x")
    assert "200 identity classes × 8 faces (chance 0.5%), 7 expression classes × 200 faces (chance 14.3%)" in md
    assert "median 16.20 mm apart" in md
    assert ("| `training/runs/gan/x/checkpoint_step5000.pt` (5000) | identity: label codes, prior other codes | 1600 | "
            "24.9 | 145 | 15.6 | 0.23 | 1.7 | 9.02 | 4.24 | 4.23 | 4.9 |") in md
    assert "| expression: label codes, prior other codes | 1400 | 24.9 | 145 | 15.6 | 0.23 | 50.0 |" in md
    assert "| neutral | happiness |" in md
    assert "| `training/runs/gan/x/checkpoint_step5000.pt` (5000) | label codes, prior other codes | 90.0 | 10.0 |" in md
    assert "Median size of the expression part" in md
    assert "| `training/runs/gan/x/checkpoint_step5000.pt` (5000) | label codes, prior other codes | 5.79 | 11.38 |" in md
    assert "| real train faces | identity: corpus | 1600 | – | – | – | – | 100.0 | 0.29 | 4.33 | 0.29 | – |" in md
    assert "| `training/runs/gan/x/checkpoint_step5000.pt` (5000) | 99.9, 1.00 |" in md


def test_bundle_presets_are_judged_against_the_classes_they_are_named_after():
    import torch

    from mien_training.gan import label_code_report as lcr

    class Model:   # decodes a face whose first coordinate is the identity code's first entry
        presets = ([{"name": f"identity_{n}", "factor": "identity", "code": [float(n), 0.0]} for n in ("7", "3")]
                   + [{"name": n, "factor": "expression", "code": [float(k)]} for k, n in enumerate(("neutral", "joy"))]
                   + [{"name": "viseme_sil", "factor": "viseme", "code": [5.0]}])

        def sample_codes(self, n, *, generator):
            return {"identity": torch.randn(n, 2, generator=generator), "expression": torch.randn(n, 1, generator=generator),
                    "viseme": torch.randn(n, 1, generator=generator)}

        def decode(self, codes, *, vertices=None):
            x = torch.zeros(len(codes["identity"]), 4, 3)
            x[:, 0, 0], x[:, 0, 1], x[:, 0, 2] = codes["identity"][:, 0], codes["expression"][:, 0], codes["viseme"][:, 0]
            return x[:, vertices] if vertices is not None else x

    class Setup:
        names = {"identity": ("3", "5", "7"), "expression": ("neutral", "joy", "fear")}
        seed = 0

        class readout:
            region = 4

        calls = []

        def parts(self, faces):
            return {"identity": faces[:, 0, :1], "expression": faces[:, 0, 1:2], "viseme": faces[:, 0, 2:]}

        def row(self, factor, kind, *, logits, parts, targets):
            self.calls.append((factor, kind, parts, targets))
            return {"factor": factor, "kind": kind}

    s = Setup()
    rows = lcr.measure_bundle(Model(), setup=s)
    assert [(r["factor"], r["kind"]) for r in rows] == [
        ("identity", "2 presets, prior other codes"), ("identity", "2 presets, neutral + viseme_sil presets"),
        ("expression", "2 presets, prior other codes")]
    (_, _, p_id, t_id), (_, _, p_neu, _), (_, _, p_exp, t_exp) = s.calls
    n = lcr.PRESET_FACES
    assert len(t_id) == 2 * n and set(t_id[:n]) == {0} and set(t_id[n:]) == {2}   # '3' is class 0, '7' class 2
    assert np.allclose(p_id["identity"][:n], 3.0) and np.allclose(p_id["identity"][n:], 7.0)
    assert np.allclose(p_neu["expression"], 0.0) and np.allclose(p_neu["viseme"], 5.0)   # neutral + sil presets
    assert set(t_exp[:n]) == {0} and set(t_exp[n:]) == {1} and np.allclose(p_exp["expression"][n:], 1.0)


def test_card_section_states_the_bundle_presets_ground_truth_and_replaces_itself(tmp_path):
    from mien_training.gan.label_code_report import CARD_BEGIN, CARD_END, card_section
    from mien_training.report_files import update_card_section

    rows = [{"factor": "identity", "kind": "6 presets, prior other codes", "faces": 1200, "nearest_mm": 4.1,
             "gt_accuracy": 0.0, "own_mm": 10.33, "other_mm": 4.13},
            {"factor": "identity", "kind": "6 presets, neutral + viseme_sil presets", "faces": 1200, "nearest_mm": 3.8,
             "gt_accuracy": 0.01, "own_mm": 9.74, "other_mm": 3.78},
            {"factor": "expression", "kind": "7 presets, prior other codes", "faces": 1400, "nearest_mm": 3.6,
             "gt_accuracy": 0.403, "own_mm": 4.59, "other_mm": 3.88,
             "gt_accuracy_by_class": {"neutral": 0.9, "anger": 0.25}}]
    d = {"models": [{"checkpoint": "real train faces", "step": None, "rows": []},
                    {"checkpoint": "bundle `assets/models/ict-gan`", "step": None, "rows": rows}],
         "classes": {"identity": 200, "expression": 7}, "between_identities_mm": 13.16, "finished": "2026-12-18 UTC"}
    sec = card_section(d, command="python -m mien_training.gan.label_code_report --gan-bundle b")
    assert sec.startswith(CARD_BEGIN) and sec.rstrip().endswith(CARD_END)
    assert "on 40.3% of the faces (chance 14.3%): neutral 90.0%, anger 25.0%;" in sec
    assert "own on 0.0% of the faces (chance 0.5%); a median 10.33 mm from it and 4.13 mm" in sec
    assert "noise 0: nearest training identity = the preset's own on 1.0%" in sec
    card = tmp_path / "MODEL_CARD.md"
    card.write_text("# m\n\n## Limitations\n\n- l\n")
    update_card_section(card, sec, begin=CARD_BEGIN, end=CARD_END)
    update_card_section(card, sec.replace("40.3", "41.0"), begin=CARD_BEGIN, end=CARD_END)
    text = card.read_text()
    assert text.count(CARD_BEGIN) == 1 and "41.0%" in text and text.index(CARD_BEGIN) < text.index("## Limitations")
    with pytest.raises(ValueError):
        card_section({**d, "models": d["models"][:1]}, command="c")


def test_expression_rows_measure_the_size_of_the_expression_part_per_class():
    from mien_training.gan.label_code_report import _Setup

    setup = object.__new__(_Setup)                 # only what row() reads
    setup.names = {"expression": ("neutral", "joy")}
    setup.metric = {"expression": np.diag([4.0, 1.0])}
    setup.centres = {"expression": np.array([[0.0, 0.0], [1.0, 0.0]])}
    w = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 4.0], [0.0, 2.0]])
    r = setup.row("expression", "faces", logits=None, parts={"expression": w}, targets=np.array([0, 1, 1, 0]))
    # sizes sqrt(w' M w): 0, 2, sqrt(36 + 16), 2
    assert r["part_mm_by_class"] == {"neutral": pytest.approx(1.0), "joy": pytest.approx((2 + np.sqrt(52)) / 2)}
