"""The GAN bundle exporter (``mien_training.export.gan_bundle``) on a tiny untrained generator:
ONNX I/O contract, fp16 weights + folded casts, ONNX Runtime == PyTorch, the manifest and the
parity fixture. Fast (a few seconds), no corpus and no trained checkpoint needed."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

TRAINING = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(TRAINING))

from mien_training.bundles.gan import FACTORS, GanTemplate  # noqa: E402
from mien_training.bundles.ort import ort_session  # noqa: E402
from mien_training.export.gan_bundle import (export_run, factor_priors, label_presets,  # noqa: E402
                                             round_generator_fp16, write_gan_bundle)
from mien_training.export.gan_checks import compare_outputs, ort_cast_folding  # noqa: E402
from mien_training.export.gan_parity import parity_cases, write_parity_fixture  # noqa: E402
from mien_training.gan.checkpoint import GanMeta, save_checkpoint  # noqa: E402
from mien_training.gan.config import GanConfig, GeneratorConfig, LossConfig  # noqa: E402
from mien_training.gan.generator import Generator  # noqa: E402

torch.set_num_threads(1)
DIMS = {"identity": 65, "expression": 20, "viseme": 10, "noise": 5}
EMOTIONS = ["neutral", "anger", "disgust", "fear", "happiness", "sadness", "surprise"]
VISEMES = ["sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "I", "O", "U"]
SIDE = 20  # template: a SIDE x SIDE grid, 400 vertices (3 n >= 1024: the reference buffer is fp16-eligible)
TINY = SIDE * SIDE


def tiny_generator(*, seed: int = 0) -> Generator:
    """The project's Generator on a 400-vertex grid, hidden 32, random (untrained) weights at a
    trained-like scale (displacements of a few mm)."""
    g = torch.Generator().manual_seed(seed)
    ref = grid_template().positions + np.random.default_rng(seed).normal(0, 20.0, (TINY, 3))
    gen = Generator(reference=ref, config=GeneratorConfig(hidden=32))
    with torch.no_grad():
        for p in gen.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * (0.3 if p.ndim > 1 else 0.1))
    return gen.eval()


def grid_template() -> GanTemplate:
    ij = np.stack(np.meshgrid(np.arange(SIDE), np.arange(SIDE), indexing="ij"), -1).reshape(-1, 2)
    pos = np.concatenate([ij * 5.0, np.zeros((len(ij), 1))], axis=1)
    tris = []
    for i in range(SIDE - 1):
        for j in range(SIDE - 1):
            a = i * SIDE + j
            tris += [[a, a + SIDE, a + 1], [a + 1, a + SIDE, a + SIDE + 1]]
    return GanTemplate(positions=pos, triangles=np.asarray(tris), uvs=ij / (SIDE - 1.0),
                       landmarks=np.arange(0, 68 * 3, 3), eval_vertex_count=300)


def stand_in_meta(seed: int = 1) -> tuple[dict, dict]:
    rng = np.random.default_rng(seed)
    names = {"identity": [f"train{k:03d}" for k in range(9)], "expression": EMOTIONS, "viseme": VISEMES}
    codes = {"identity": rng.standard_normal((9, 65)), "expression": rng.standard_normal((7, 20)),
             "viseme": rng.standard_normal((15, 10))}
    return names, codes


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("gan") / "tiny-gan"
    gen32 = tiny_generator()
    gen16, kept = round_generator_fp16(generator=gen32, n_vertices=TINY)
    names, codes = stand_in_meta()
    presets = label_presets(label_names=names, fixed_codes=codes, factor_dims=DIMS)
    priors = factor_priors(factor_dims=DIMS)
    manifest, conv = write_gan_bundle(out=out, generator=gen16, factor_dims=DIMS, template=grid_template(),
                                      priors=priors, presets=presets, bundle_id="tiny-gan", model_card="# tiny\n")
    return {"out": out, "gen32": gen32, "gen16": gen16, "kept": kept, "manifest": manifest, "conv": conv,
            "presets": presets, "priors": priors}


def test_graph_contract_and_fp16_storage(exported):
    out, conv = exported["out"], exported["conv"]
    m = onnx.load(str(out / "decoder.onnx"))
    assert m.opset_import[0].version >= 17
    ins = [(i.name, [d.dim_value or -1 for d in i.type.tensor_type.shape.dim]) for i in m.graph.input]
    assert ins == [(f, [-1, DIMS[f]]) for f in FACTORS]
    assert [(o.name, [d.dim_value or -1 for d in o.type.tensor_type.shape.dim]) for o in m.graph.output] == \
        [("vertices", [-1, TINY, 3])]
    inits = {i.name: i for i in m.graph.initializer}
    assert sum(i.data_type == onnx.TensorProto.FLOAT16 for i in inits.values()) == conv["fp16_initializers"] >= 3
    # the reference mesh stays float32 and exact
    assert exported["kept"] == ["reference"] and len(conv["kept_fp32"]) == 1
    ref = onnx.numpy_helper.to_array(inits[conv["kept_fp32"][0]])
    assert ref.dtype == np.float32
    np.testing.assert_array_equal(ref.reshape(-1, 3), exported["gen32"].reference.numpy())
    assert exported["gen16"].reference.equal(exported["gen32"].reference)
    assert not exported["gen16"].fc2.weight.equal(exported["gen32"].fc2.weight)
    # rounded before export: the fp16 conversion changed nothing
    assert conv["fp16_conversion_max_change"] == 0.0
    fold = ort_cast_folding(out / "decoder.onnx")
    assert fold["cast_nodes"] == conv["fp16_initializers"]
    assert fold["cast_nodes_after_ort_folding"] == 0 and fold["fp16_initializers_after_ort_folding"] == 0


def test_ort_matches_pytorch(exported):
    out = exported["out"]
    s = ort_session(out / "decoder.onnx")
    rng = np.random.default_rng(3)
    for b in (1, 7):
        feeds = {f: rng.standard_normal((b, DIMS[f])).astype(np.float32) for f in FACTORS}
        y = s.run(None, feeds)[0]
        with torch.no_grad():
            ref = exported["gen16"](*(torch.from_numpy(feeds[f]) for f in FACTORS)).numpy()
        assert y.shape == (b, TINY, 3) and y.dtype == np.float32
        np.testing.assert_allclose(y, ref, atol=1e-4, rtol=0)
    codes = {f: rng.standard_normal((40, DIMS[f])).astype(np.float32) for f in FACTORS}
    c = compare_outputs(path=out / "decoder.onnx", generator16=exported["gen16"], generator32=exported["gen32"],
                        codes=codes, chunk=16)
    assert c["codes"] == 40 and c["ort_finite"]
    assert c["ort_vs_torch_fp16_weights_max_abs_mm"] < 1e-4
    # the weight rounding is visible (so a 1e-3 mm parity tolerance tells the two models apart)
    assert c["torch_fp16_vs_fp32_max_vertex_mm"] > 10 * c["ort_vs_torch_fp16_weights_max_abs_mm"]


def test_manifest(exported):
    out = exported["out"]
    m = json.loads((out / "manifest.json").read_text())
    assert m == exported["manifest"]
    assert (m["format"], m["format_version"], m["kind"], m["units"], m["id"]) == ("mien-bundle", 1, "gan", "mm",
                                                                                  "tiny-gan")
    assert [(f["name"], f["dim"]) for f in m["factors"]] == [(f, DIMS[f]) for f in FACTORS]
    for f in m["factors"]:
        assert f["prior"]["mean"] == [0.0] * f["dim"] and f["prior"]["std"] == [1.0] * f["dim"]
    assert "encoder" not in m["graphs"] and "heightmap" not in m and "native" not in m
    assert [i["name"] for i in m["graphs"]["decoder"]["inputs"]] == list(FACTORS)
    assert m["graphs"]["decoder"]["outputs"][0]["shape"] == [-1, TINY, 3]
    groups = {}
    for p in m["presets"]:
        groups.setdefault(p["group"], []).append(p)
        assert len(p["code"]) == DIMS[p["factor"]]
    assert [p["name"] for p in groups["emotion"]] == EMOTIONS
    assert {p["factor"] for p in groups["emotion"]} == {"expression"}
    assert [p["name"] for p in groups["viseme"]] == [f"viseme_{v}" for v in VISEMES]
    assert {p["factor"] for p in groups["viseme"]} == {"viseme"}
    assert len(groups["identity"]) == 6
    _, codes = stand_in_meta()
    np.testing.assert_allclose(groups["viseme"][10]["code"], codes["viseme"][10].astype(np.float32))
    text = (out / "template.obj").read_text().splitlines()
    assert sum(t.startswith("v ") for t in text) == TINY
    assert sum(t.startswith("f ") for t in text) == m["template"]["triangle_count"]


def test_parity_fixture_round_trip(exported, tmp_path):
    out = exported["out"]
    cases = parity_cases(priors=exported["priors"], presets=exported["presets"])
    names = [c["name"] for c in cases]
    assert names[0] == "prior_mean" and set(EMOTIONS) <= set(names) and "random_1" in names
    fx = write_parity_fixture(path=tmp_path / "ref.json", bundle=out, generator16=exported["gen16"],
                              generator32=exported["gen32"], cases=cases, step=7, bundle_label="tiny")
    assert fx["bytes"] < 200 * 1024
    doc = json.loads((tmp_path / "ref.json").read_text())
    idx = doc["vertex_indices"]
    s = ort_session(out / "decoder.onnx")
    by_name = {p["name"]: p for p in exported["manifest"]["presets"]}
    for c in doc["cases"]:
        for factor, preset in c["presets"].items():   # the codes are the manifest's preset codes
            assert c["codes"][factor] == by_name[preset]["code"]
        y = s.run(None, {f: np.asarray(c["codes"][f], np.float32)[None] for f in FACTORS})[0][0]
        np.testing.assert_allclose(y[idx], np.asarray(c["vertices"]), atol=doc["tolerance_mm"], rtol=0)
        assert abs(float(y.astype(np.float64).sum()) - c["checksum_sum"]) < 1e-2
    # the fp32 generator lies outside the tolerance: the fixture tells the two models apart
    assert max(c["fp16_vs_fp32_weights_max_abs_mm"] for c in doc["cases"]) > doc["tolerance_mm"]


def test_bad_inputs_are_refused(tmp_path):
    names, codes = stand_in_meta()
    bad = dict(codes, viseme=codes["viseme"][:, :9])
    with pytest.raises(ValueError, match="viseme"):
        label_presets(label_names=names, fixed_codes=bad, factor_dims=DIMS)
    dup = dict(names, expression=["neutral"] * 7)
    with pytest.raises(ValueError, match="duplicate"):
        label_presets(label_names=dup, fixed_codes=codes, factor_dims=DIMS)
    pri = factor_priors(factor_dims=DIMS, config={"prior_std": {"noise": 0.5}})
    assert pri["noise"][1].tolist() == [0.5] * 5 and pri["identity"][1].tolist() == [1.0] * 65
    gen16, _ = round_generator_fp16(generator=tiny_generator(), n_vertices=TINY)
    tpl = grid_template()
    broken = GanTemplate(positions=tpl.positions, triangles=tpl.triangles + 1, uvs=tpl.uvs, landmarks=tpl.landmarks,
                         eval_vertex_count=300)
    with pytest.raises(ValueError, match="triangle"):
        write_gan_bundle(out=tmp_path / "b", generator=gen16, factor_dims=DIMS, template=broken,
                         priors=factor_priors(factor_dims=DIMS), presets=[])


def test_export_run_from_a_checkpoint(tmp_path):
    """The CLI path: a checkpoint written by ``gan.checkpoint.save_checkpoint`` -> bundle, model
    card ("not yet evaluated" without gan.json, the metrics once it exists), fixture, report."""
    names, codes = stand_in_meta()
    gen = tiny_generator(seed=3)
    # a run that used the same-identity pair critic (gan/pair_critic.py): the card must say so
    meta = GanMeta(config=GanConfig(generator=GeneratorConfig(hidden=32), loss=LossConfig(lambda_pair=1.0)), step=12,
                   label_names={k: tuple(v) for k, v in names.items()},
                   fixed_codes={k: v.astype(np.float32) for k, v in codes.items()}, ablation="none",
                   corpus_cache_key="corpus-test")
    save_checkpoint(tmp_path / "run", meta=meta, generator=gen)
    ev = {"kind": "eval", "step": 12, "acc_real_train_identity": 0.9, "acc_fake_identity": 0.02,
          "acc_real_train_expression": 1.0, "acc_fake_expression": 0.95}
    (tmp_path / "run" / "metrics.jsonl").write_text(json.dumps({"kind": "train", "step": 12}) + "\n" + json.dumps(ev))
    (tmp_path / "run" / "sanity.json").write_text(json.dumps({"step": 11, "expression_argmax_matches": 0}))
    # its history: copied in at step 5 from a run without the pair critic, then resumed twice (the start at the
    # exported step 12 did not train it)
    from mien_training.gan.config import gan_config_to_dict
    then = gan_config_to_dict(meta.config)
    then["loss"]["lambda_pair"] = 0.0
    (tmp_path / "run" / "history.jsonl").write_text("\n".join(json.dumps(r) for r in (
        {"kind": "origin", "step": 5, "note": "copied from runs/gan/other at step 5"},
        {"kind": "start", "step": 5, "resumed": True, "threads": 1, "utc": "t1", "output_subspace": None, "config": then},
        {"kind": "start", "step": 9, "resumed": True, "threads": 2, "utc": "t2", "output_subspace": None,
         "config": gan_config_to_dict(meta.config)},
        {"kind": "start", "step": 12, "resumed": True, "threads": 2, "utc": "t3", "output_subspace": None,
         "config": then}, {"kind": "start", "step": None})) + "\nnot json\n")
    kw = dict(run=tmp_path / "run", out=tmp_path / "ict-gan", fixture=tmp_path / "ref.json",
              report_path=tmp_path / "gan_export.json", check_codes=16, template=grid_template())
    r = export_run(metrics_path=tmp_path / "absent.json", **kw)
    card = (tmp_path / "ict-gan" / "MODEL_CARD.md").read_text()
    assert "Not yet evaluated" in card and "ICT Face Model" in card and "MIT" in card and "12 generator steps" in card
    # the run's own eval record of this step is used (and its weak identity accuracy named), the stale sanity not
    assert "| G(fixed label code) | 2.0% | 95.0% |" in card and "identity label in only 2%" in card
    assert "Emotion fields" not in card
    assert "- step 5: copied from runs/gan/other at step 5" in card
    assert "- from step 5 (resumed, t1, 1 thread(s)): no output subspace; settings then, changed by the exported" \
           " step: loss.lambda_pair: 0 -> 1." in card
    assert "- from step 9 (resumed, t2, 2 thread(s)): no output subspace." in card and "(resumed, t3" not in card
    assert "same-identity pair critic" in card and "weight lambda_pair 1.0 in the generator loss" in card
    c = r["checks"]
    assert c["compare"]["ort_vs_torch_fp16_weights_max_abs_mm"] < 1e-4 and c["batch_shapes_ok"]
    assert c["cast_folding"]["cast_nodes_after_ort_folding"] == 0
    assert r["presets"] == {"emotion": 7, "viseme": 15, "identity": 6}
    assert 1e-4 <= r["parity_tolerance_mm"] <= 1e-3
    assert json.loads((tmp_path / "gan_export.json").read_text())["step"] == 12
    m = json.loads((tmp_path / "ict-gan" / "manifest.json").read_text())
    assert m["id"] == "ict-gan" and m["kind"] == "gan"
    # an evaluation in the schema of mien_training.evaluate_gan, of this run at another step
    row = {"decoupling": {"identity": {"percent_same": 97.25}, "expression": {"percent_same": 81.5},
                          "expression_only": {"percent_same": 70.0}, "viseme_only": {"percent_same": 60.0}},
           "ground_truth": {"expression_ratio": 0.42}, "diversity": {"global": 4.1, "identity": 2.0, "expression": 3.0},
           "specificity": {"mean_mm": 1.234}, "landmarks": {k: {"rmse_mm": 2.5} for k in ("0", "0.01", "10")}}
    ev = {"command": "python -m mien_training.evaluate_gan", "finished_utc": "now",
          "data": {"diversity": {"global": 4.5, "identity": 2.2, "expression": 3.3},
                   "ground_truth": {"expression_ratio": 0.1}},
          "results": {"GAN (full)": row}, "gan_runs": {"GAN (full)": {"run": "training/runs/gan/run", "step": 10}},
          "missing": [{"name": "GAN w/o feature loss", "why": "no checkpoint.pt"}]}
    (tmp_path / "gan.json").write_text(json.dumps(ev))
    export_run(metrics_path=tmp_path / "gan.json", **kw)
    card = (tmp_path / "ict-gan" / "MODEL_CARD.md").read_text()
    assert "Not yet evaluated" not in card and "| **GAN (full)** | 97.2 | 81.5 | 0.42 |" in card
    assert "| 1.23 |" in card and "re-run the evaluation" in card and "GAN w/o feature loss (no checkpoint.pt)" in card
    (tmp_path / "gan.json").write_text(json.dumps({"other": {"specificity_mm": 1.5}}))
    export_run(metrics_path=tmp_path / "gan.json", **kw)
    assert "| other.specificity_mm | 1.5 |" in (tmp_path / "ict-gan" / "MODEL_CARD.md").read_text()


def test_export_of_a_weight_average_says_so_and_takes_its_runs_history(tmp_path):
    """``gan.weight_average`` of two kept checkpoints -> bundle: the card names the averaged steps and the
    source run's history, and uses no eval record (the run's record of the last step is another generator's)."""
    from mien_training.gan.weight_average import average_checkpoints

    names, codes = stand_in_meta()
    run = tmp_path / "run"
    for step, seed in ((10, 3), (12, 4)):
        gen = tiny_generator(seed=3)                        # one reference mesh; the weights differ by step
        with torch.no_grad():
            for p in gen.parameters():
                p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(seed)) * 0.05)
        meta = GanMeta(config=GanConfig(generator=GeneratorConfig(hidden=32)), step=step,
                       label_names={k: tuple(v) for k, v in names.items()},
                       fixed_codes={k: v.astype(np.float32) for k, v in codes.items()}, ablation="none",
                       corpus_cache_key="corpus-test")
        save_checkpoint(run / f"checkpoint_step{step}.pt", meta=meta, generator=gen)
    (run / "metrics.jsonl").write_text(json.dumps({"kind": "eval", "step": 12, "acc_fake_identity": 0.5}))
    # the folder the average is written to has an eval record of its step too (another generator's)
    (tmp_path / "metrics.jsonl").write_text(json.dumps({"kind": "eval", "step": 12, "acc_fake_identity": 0.5}))
    (run / "history.jsonl").write_text(json.dumps({"kind": "origin", "step": 0, "note": "a test run"}) + "\n")
    avg = average_checkpoints([run / "checkpoint_step10.pt", run / "checkpoint_step12.pt"], out=tmp_path / "avg.pt")
    (tmp_path / "sanity_avg.json").write_text(json.dumps({"step": 12, "specificity_mm_samples": 2.5}))
    r = export_run(run=avg, out=tmp_path / "ict-gan", fixture=tmp_path / "ref.json",
                   report_path=tmp_path / "gan_export.json", check_codes=16, template=grid_template(),
                   metrics_path=tmp_path / "absent.json")
    card = (tmp_path / "ict-gan" / "MODEL_CARD.md").read_text()
    assert "Generator weights: the element-wise mean of the 2 generators of steps 10, 12 of" in card
    assert "- step 0: a test run" in card and "G(fixed label code)" not in card
    assert [a["step"] for a in r["averaged_from"]] == [10, 12] and r["step"] == 12
    assert r["checks"]["compare"]["ort_vs_torch_fp16_weights_max_abs_mm"] < 1e-4
    # the quick checks name the average's own sanity file, and no metrics.jsonl (it has none of its own)
    quick = next(line for line in card.splitlines() if line.startswith("Quick checks"))
    assert "sanity_avg.json` of `gan.sanity`" in quick and "metrics.jsonl" not in quick
    assert set(r["checks"]["training_run"]) == {"sanity", "sanity_file"}
    assert "Specificity (mean distance of prior samples to the nearest training face): 2.50 mm" in card


def test_run_checks_of_a_kept_checkpoint_read_its_own_step(tmp_path):
    """A kept checkpoint (``checkpoint_step<N>.pt``) exported while the run went on: the eval record of
    step N (not the run's last one) and that checkpoint's sanity file (``sanity_checkpoint_step<N>.json``)."""
    from mien_training.export.model_card import run_checks

    run = tmp_path / "run"
    run.mkdir()
    recs = [{"kind": "eval", "step": 12, "acc_fake_identity": 0.1}, {"kind": "train", "step": 12},
            {"kind": "eval", "step": 12, "acc_fake_identity": 0.3}, {"kind": "eval", "step": 14, "acc_fake_identity": 0.9}]
    (run / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in recs) + "\n{broken")
    (run / "sanity.json").write_text(json.dumps({"step": 14, "specificity_mm_samples": 1.0}))
    (run / "sanity_checkpoint_step12.json").write_text(json.dumps({"step": 12, "specificity_mm_samples": 2.0}))
    kept = run_checks(run / "checkpoint_step12.pt", step=12)
    assert kept["eval"]["acc_fake_identity"] == 0.3 and kept["sanity"]["specificity_mm_samples"] == 2.0
    last = run_checks(run / "checkpoint.pt", step=14)
    assert last["eval"]["acc_fake_identity"] == 0.9 and last["sanity"]["specificity_mm_samples"] == 1.0
    assert run_checks(run, step=14) == last
    assert run_checks(run / "checkpoint_step13.pt", step=13) == {}
    assert run_checks(run / "checkpoint.pt", step=14, training_eval=False) == {
        "sanity": {"step": 14, "specificity_mm_samples": 1.0}, "sanity_file": "sanity.json"}


def test_checkpoint_meta_reads_the_meta_of_a_checkpoint_without_its_tensors(tmp_path):
    """``checkpoint_meta`` (memory-mapped, for gan.train's config read before the state is loaded) gives the
    same meta as a full ``load_checkpoint``; a file that is not a GAN checkpoint is a ValueError."""
    from mien_training.gan.checkpoint import checkpoint_meta, load_checkpoint

    names, codes = stand_in_meta()
    meta = GanMeta(config=GanConfig(generator=GeneratorConfig(hidden=32)), step=7,
                   label_names={k: tuple(v) for k, v in names.items()},
                   fixed_codes={k: v.astype(np.float32) for k, v in codes.items()}, ablation="no_laplacian",
                   corpus_cache_key="corpus-test")
    save_checkpoint(tmp_path / "run", meta=meta, generator=tiny_generator(seed=1))
    lazy, full = checkpoint_meta(tmp_path / "run"), load_checkpoint(tmp_path / "run")[1]
    assert (lazy.config, lazy.step, lazy.label_names, lazy.ablation, lazy.corpus_cache_key) == (
        full.config, 7, full.label_names, "no_laplacian", "corpus-test")
    assert lazy.fixed_codes.keys() == full.fixed_codes.keys()
    for k, v in full.fixed_codes.items():
        np.testing.assert_array_equal(lazy.fixed_codes[k], v)
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a"):
        checkpoint_meta(tmp_path / "other.pt")


def test_export_run_folds_an_output_subspace_into_the_plain_graph(tmp_path):
    """A run trained with its output subspace (``GeneratorConfig.output_subspace_tolerance_mm``): the bundle is
    the plain MLP graph (no projection buffers), ONNX Runtime gives the trained generator's faces, the card
    names the subspace and its rank."""
    from mien_training.gan.checkpoint import load_generator
    from mien_training.gan.output_subspace import OutputSubspaceConfig, fit_output_subspace

    names, codes = stand_in_meta()
    gen = tiny_generator(seed=4)
    rng = np.random.default_rng(0)
    base = gen.reference.numpy()
    modes = rng.standard_normal((8, TINY, 3)).astype(np.float32)
    faces = lambda n, seed: (base + np.einsum("nk,kvc->nvc", np.random.default_rng(seed).standard_normal((n, 8)),  # noqa: E731
                                             modes)).astype(np.float32)
    sub = fit_output_subspace(faces(60, 1), faces(20, 2), config=OutputSubspaceConfig(tolerance_mm=0.01))
    assert sub.rank == 8
    gen.set_output_subspace(mean=sub.mean, basis=sub.basis)
    meta = GanMeta(config=GanConfig(generator=GeneratorConfig(hidden=32, output_subspace_tolerance_mm=0.01)), step=5,
                   label_names={k: tuple(v) for k, v in names.items()},
                   fixed_codes={k: v.astype(np.float32) for k, v in codes.items()}, ablation="none",
                   corpus_cache_key="corpus-test")
    save_checkpoint(tmp_path / "run", meta=meta, generator=gen)
    r = export_run(run=tmp_path / "run", out=tmp_path / "b", fixture=tmp_path / "ref.json",
                   report_path=tmp_path / "rep.json", check_codes=8, template=grid_template(),
                   metrics_path=tmp_path / "absent.json")
    assert r["checks"]["output_subspace_rank"] == 8
    card = (tmp_path / "b" / "MODEL_CARD.md").read_text()
    assert "output subspace in training" in card and "(rank 8," in card and "rank-8 principal subspace" in card
    sess = ort_session(tmp_path / "b" / "decoder.onnx")
    assert {i.name for i in sess.get_inputs()} == set(FACTORS)
    trained, _ = load_generator(tmp_path / "run")
    z = trained.sample_codes(batch=4, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        want = trained(**z).numpy()
    got = sess.run(None, {f: z[f].numpy() for f in FACTORS})[0]
    assert np.abs(got - want).max() < 0.05          # fp16 weights of ~100 mm faces
    assert r["checks"]["compare"]["ort_vs_torch_fp16_weights_max_abs_mm"] < 1e-4
    # a candidate evaluated as a bundle: the card shows the named row; a row the evaluation lacks is refused
    # before anything is written
    chance = {"identity": {"percent_same": 0.5}, "expression": {"percent_same": 20.0}}
    row = {"decoupling": {"identity": {"percent_same": 99.5}, "expression": {"percent_same": 60.0}, "chance": chance},
           "ground_truth": {"expression_ratio": 0.5}, "diversity": {"global": 4.0, "identity": 2.0, "expression": 3.0},
           "specificity": {"mean_mm": 1.5}, "landmarks": {k: {"rmse_mm": 2.0} for k in ("0", "0.01", "10")}}
    earlier = dict(row, decoupling={"identity": {"percent_same": 90.0}, "expression": {"percent_same": 40.0},
                                    "chance": chance})
    ev = {"command": "python -m mien_training.evaluate_gan --bundle ...", "finished_utc": "now",
          "data": {"diversity": {"global": 4.5, "identity": 2.2, "expression": 3.3}, "ground_truth": {"expression_ratio": 0.1}},
          "results": {"GAN (folder before)": earlier, "GAN (candidate)": row,
                      "MAE": dict(row, specificity={"mean_mm": 1.0})},
          # the first bundle row (the report checks its goals on it) is what the output folder held before
          "gan_runs": {"GAN (folder before)": {"run": None, "bundle": str(tmp_path / "b"), "decoder_sha256": "cd" * 32},
                       "GAN (candidate)": {"run": None, "bundle": "training/runs/bundles/x", "decoder_sha256": "ab" * 32}}}
    (tmp_path / "ev.json").write_text(json.dumps(ev))
    kw = dict(run=tmp_path / "run", out=tmp_path / "b", fixture=tmp_path / "ref.json", report_path=tmp_path / "rep.json",
              check_codes=8, template=grid_template(), metrics_path=tmp_path / "ev.json")
    export_run(metrics_row="GAN (candidate)", **kw)
    card = (tmp_path / "b" / "MODEL_CARD.md").read_text()
    assert "This bundle is the row **GAN (candidate)**" in card and "| **GAN (candidate)** | 99.5 | 60.0 |" in card
    assert "specificity 1.50 mm vs 1.00 mm" in card
    # the card checks the goals on its own row, not on the report's first row, and says which row is the folder's past
    goals = card[card.index("Against the evaluation's goals"):]
    assert goals.startswith("Against the evaluation's goals (this bundle's row of")
    assert "- Checked on **GAN (candidate)**" in goals and "Identity decoupling ≥ 98%: GAN 99.5% — met" in goals
    assert "GAN 60.0% vs MAE 60.0% — **missed**" in goals and "- GAN (folder before) (" in goals
    assert f"previous version, kept in the repository's history): GAN (folder before) (decoder.onnx sha256 {'cd' * 6}…)" in card
    before = (tmp_path / "b" / "decoder.onnx").stat().st_mtime_ns
    with pytest.raises(ValueError, match="no row"):
        export_run(metrics_row="GAN (other)", **dict(kw, out=tmp_path / "c"))
    assert not (tmp_path / "c").exists() and (tmp_path / "b" / "decoder.onnx").stat().st_mtime_ns == before


SHIPPED = TRAINING.parent / "assets" / "models" / "ict-gan"


@pytest.mark.skipif(not (SHIPPED / "decoder.onnx").is_file(), reason="the shipped ict-gan bundle is not checked out")
def test_the_shipped_bundle_re_exports_byte_identically(tmp_path):
    """The shipped generator read back from its decoder.onnx and written again gives the same decoder.onnx,
    manifest.json and template.obj bytes: reading and writing agree with the format the bundle was made by."""
    from mien_training.bundles.gan import load_bundle_generator

    man = json.loads((SHIPPED / "manifest.json").read_text())
    v, vt, f = [], [], []
    for line in (SHIPPED / "template.obj").read_text().splitlines():
        p = line.split()
        if p and p[0] == "v":
            v.append([float(x) for x in p[1:4]])
        elif p and p[0] == "vt":
            vt.append([float(x) for x in p[1:3]])
        elif p and p[0] == "f":
            f.append([int(x.split("/")[0]) - 1 for x in p[1:4]])
    t = man["template"]
    tpl = GanTemplate(positions=np.asarray(v), triangles=np.asarray(f, np.int64), uvs=np.asarray(vt),
                      landmarks=np.asarray(t["landmarks"], np.int64),
                      eval_vertex_count=int(t["evaluation_region"]["vertex_count"]))
    bg = load_bundle_generator(SHIPPED)
    gen16, _ = round_generator_fp16(generator=bg.generator, n_vertices=tpl.vertex_count)
    write_gan_bundle(out=tmp_path / "ict-gan", generator=gen16, factor_dims={x["name"]: x["dim"] for x in man["factors"]},
                     template=tpl, priors=bg.priors, presets=bg.presets, bundle_id=man["id"], model_card="")
    for name in ("decoder.onnx", "manifest.json", "template.obj"):
        assert (tmp_path / "ict-gan" / name).read_bytes() == (SHIPPED / name).read_bytes(), name
