"""gan.identity_drift_report: the pairs are the identity-decoupling test's own, the ground-truth drift of an
additive model is zero, and the summary bins and splits the pairs as it says."""

from __future__ import annotations

import numpy as np
import pytest

from mien_training.evaluation.decoupling_ground_truth import IctReadout
from mien_training.evaluation.decoupling_embedding import EmbeddingDecouplingConfig, embedding_decoupling
from mien_training.evaluation.face_models import LinearFaceModel
from mien_training.gan.identity_drift_report import (DriftConfig, _reading, drift_summary, identity_part_rms_mm,
                                                     pair_drift, render)

V = 6   # vertices of the toy face


def _toy():
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3 * V, 4)))
    id_basis, exp_basis = q[:, :2], q[:, 2:]
    model = LinearFaceModel(name="toy", mean=np.zeros(3 * V), id_basis=id_basis, exp_basis=exp_basis,
                            prior_mean={"identity": np.zeros(2), "expression": np.zeros(2)},
                            prior_std={"identity": np.ones(2), "expression": np.ones(2)})

    class Judge:
        """Sees the identity coefficients, confused by strong expressions (a squared expression leak)."""
        thresholds = {"identity": {"tau": 0.6}}

        def embed(self, vertices, *, which):
            x = np.asarray(vertices, np.float64).reshape(len(vertices), -1)
            return x @ id_basis + 0.3 * (x @ exp_basis) ** 2

    both = np.concatenate([id_basis, exp_basis], axis=1)          # orthonormal: its pseudo-inverse is its transpose
    readout = IctReadout(mu=np.zeros(3 * V), solve=both, modes=both.T, d_id=2, region=V)
    return model, Judge(), readout


def test_pairs_are_the_decoupling_tests_and_an_additive_models_identity_does_not_drift():
    model, judge, readout = _toy()
    cfg = DriftConfig(n=40, m=5, seed=3)
    p = pair_drift(model, judge, readout, region=V, config=cfg)
    ref = embedding_decoupling(model, judge, shared=model.identity_factors, judge="identity",
                               config=EmbeddingDecouplingConfig(n=40, m=5, seed=3))
    assert 100 * p["same"].mean() == pytest.approx(ref["percent_same"])
    assert p["distance"].mean() == pytest.approx(ref["mean_distance"], rel=1e-5)
    assert 0 < p["same"].mean() < 1                                 # the toy judge errs on some pairs
    assert np.abs(p["identity_drift"]).max() < 1e-5                  # ... none of which moved the identity
    assert (p["displacement_mm"] > 0).all()
    s = drift_summary(p)
    assert s["percent_same"] == pytest.approx(ref["percent_same"])
    # sharing every factor: partner = anchor, judged the same, no displacement
    p_all = pair_drift(model, judge, readout, region=V, config=cfg, shared=("identity", "expression"))
    assert p_all["same"].all() and np.abs(p_all["displacement_mm"]).max() < 1e-6
    # the judge's errors come from strong expressions: Dec-Id falls from the smallest to the largest fifth
    assert s["by_displacement"][0]["percent_same"] > s["by_displacement"][-1]["percent_same"]


def test_summary_bins_by_displacement_and_splits_drift_by_verdict():
    disp = np.arange(1.0, 11.0)
    p = {"displacement_mm": disp, "same": disp < 7, "identity_drift": np.where(disp < 7, 0.5, 2.0),
         "distance": disp / 10}
    s = drift_summary(p, quantiles=5)
    assert [b["pairs"] for b in s["by_displacement"]] == [2, 2, 2, 2, 2]
    assert [b["percent_same"] for b in s["by_displacement"]] == [100.0, 100.0, 100.0, 0.0, 0.0]
    assert s["drift_judged_same"]["mean"] == 0.5 and s["drift_judged_different"]["mean"] == 2.0
    assert s["drift_judged_different"]["count"] == 4 and s["spearman_distance_vs_displacement"] == pytest.approx(1.0)
    floor = {"same_identity_drift": {"count": 3, "mean": 0.4, "median": 0.4, "p90": 0.5},
             "other_identity_distance": {"count": 3, "mean": 14.0, "median": 14.0, "p90": 15.0},
             "same_identity_displacement_mm": {"count": 3, "mean": 3.0, "median": 3.0, "p90": 4.0}, "pairs": 3}
    reading = _reading([{"model": "M", "summary": s}], floor)
    assert "drift 2.00 mm in identity by ground truth vs 0.50 mm for pairs judged same (x4.00)" in reading[0]
    md = render({"corpus_floor": floor, "rows": [{"model": "M", "summary": s}], "reading": reading, "seconds": 6.0,
                 "finished_utc": "t", "threads": 1, "json": "r.json", "corpus": "c", "tau": 0.4,
                 "config": {"seed": 0, "n": 5, "m": 2}}, command="cmd")
    assert "| M | 60.0 |" in md and "0.0% (9.0–10.0 mm, drift 2.00 mm)" in md


def test_identity_drift_is_the_rms_mesh_change_of_the_identity_weights():
    _, _, readout = _toy()
    w = np.array([[1.0, 0.0], [0.0, 2.0], [0.0, 0.0]])
    # orthonormal modes: |w| is the norm over all 3V coordinates, spread over V vertices
    assert identity_part_rms_mm(readout, w) == pytest.approx(np.array([1.0, 2.0, 0.0]) / np.sqrt(V))


def test_cli_refuses_a_corrupt_bundle_before_loading_anything(tmp_path, capsys):
    from mien_training.gan.identity_drift_report import main

    (tmp_path / "decoder.onnx").write_bytes(b"\x08\x07not a model")
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(SystemExit) as e:
        main(["--gan-bundle", str(tmp_path), "--out", str(tmp_path / "r.md")])
    assert e.value.code == 2 and "not a readable GAN bundle" in capsys.readouterr().err
    assert not (tmp_path / "r.md").exists()
