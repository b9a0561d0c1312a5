"""gan.recipe: the shipped recipe as one program (plain run -> fork with the output subspace -> weight
average) and its pack for a machine whose outputs come back in bounded files."""

from __future__ import annotations

import dataclasses
import io
import json
import shutil
import time
from pathlib import Path

import pytest
import torch

from mien_training.export.model_card import flatten, fmt_value
from mien_training.gan.checkpoint import checkpoint_meta, checkpoint_path, history_path, load_generator, run_history
from mien_training.gan.config import ANY_VALUE, REMOVED_SETTINGS, gan_config_to_dict
from mien_training.gan.recipe import (PackError, RecipeConfig, main, pack_average, recipe_configs, train_recipe,
                                      unpack_average)
from mien_training.gan.train import run as train_run
from test_gan_model import _tiny_config, _tiny_data

CARD = Path(__file__).resolve().parents[2] / "assets" / "models" / "ict-gan" / "MODEL_CARD.md"


def test_the_recipe_defaults_are_the_shipped_bundles_settings():
    """The fork's config, rendered as the card renders it, is the shipped card's settings table (threads aside:
    a machine setting); the plain run differs from it only by the output subspace and its length."""
    rows = {}
    lines = CARD.read_text().splitlines()
    start = lines.index("| setting | value |")
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        key, value = [c.strip() for c in line.strip("|").split("|")]
        rows[key] = value
    plain, fork = recipe_configs(RecipeConfig())
    mine = {k: fmt_value(v) for k, v in flatten(gan_config_to_dict(fork))}
    rows.pop("optim.threads"), mine.pop("optim.threads")
    # the card was written before the measured-worse experiments were removed: it lists them, each off
    for sec, removed in REMOVED_SETTINGS.items():
        for key, off in removed.items():
            shown = rows.pop(f"{sec}.{key}")
            assert off is ANY_VALUE or shown == fmt_value(list(off) if isinstance(off, tuple) else off), (key, shown)
    assert mine == rows
    p = {k: fmt_value(v) for k, v in flatten(gan_config_to_dict(plain))}
    assert {k for k in p if p[k] != mine.get(k)} == {"generator.output_subspace_tolerance_mm", "optim.steps",
                                                     "optim.keep_steps", "optim.threads"}
    assert p["optim.steps"] == "2400" and p["generator.output_subspace_tolerance_mm"] == "None"
    with pytest.raises(ValueError, match="keep_steps"):
        RecipeConfig(keep_steps=(2400, 7000))
    with pytest.raises(ValueError, match="fork_step"):
        RecipeConfig(fork_step=7000)


def _tiny_recipe(seed: int = 0) -> RecipeConfig:
    base = _tiny_config()
    return RecipeConfig(fork_step=2, steps=5, keep_steps=(4, 5), lambda_pair=1.0, output_subspace_tolerance_mm=0.5,
                        seed=seed, threads=1, base=base)


def test_the_recipe_trains_forks_averages_and_its_pack_comes_back_as_the_same_generator(tmp_path):
    torch.set_num_threads(1)
    data = _tiny_data()
    res = train_recipe(recipe=_tiny_recipe(), root=tmp_path / "dev", data=data, out=io.StringIO())
    g, meta = load_generator(res.average)
    assert meta.step == 5 and g.has_output_subspace and meta.config.loss.lambda_pair == 1.0
    hist = run_history(res.fork_run, step=None)
    assert [h["kind"] for h in hist] == ["start", "origin", "start"] and hist[1]["step"] == 2
    # packed in small parts, with a part size that splits it
    info = pack_average(root=tmp_path / "dev", pack_dir=tmp_path / "out", part_mib=0.01, extra={"seconds": 1.0})
    assert len(info["parts"]) >= 2 and "fc2.weight" in info["float16_parameters"]
    assert "reference" not in info["float16_parameters"] and info["seconds"] == 1.0
    assert {s["file"] for s in info["side_files"]} == {"fork_history.jsonl", "plain_metrics.jsonl", "fork_metrics.jsonl"}
    assert all((tmp_path / "out" / p["file"]).stat().st_size <= 0.01 * 2 ** 20 for p in info["parts"])
    # here: unpacked into another root, the same faces up to float16 weights, the history found beside it
    assert main(["unpack", "--pack-dir", str(tmp_path / "out"), "--root", str(tmp_path / "here")]) == 0
    h, hmeta = load_generator(tmp_path / "here" / "average.pt")
    assert hmeta.step == 5 and torch.equal(h.reference, g.reference) and torch.equal(h.output_basis, g.output_basis)
    assert h.fc2.weight.dtype == torch.float32
    assert torch.equal(h.fc2.weight, g.fc2.weight.half().float())
    codes = g.sample_codes(batch=4)
    with torch.no_grad():
        diff = (h(**codes) - g(**codes)).abs().max().item()
    assert 0 < diff < 1e-2
    raw = torch.load(tmp_path / "here" / "average.pt", weights_only=True)
    assert [Path(a["path"]).parent for a in raw["averaged_from"]] == [tmp_path / "here" / "fork"] * 2
    assert history_path(tmp_path / "here" / "fork").read_text() == history_path(res.fork_run).read_text()
    assert "packed_float16" not in raw


def test_an_altered_or_incomplete_pack_is_refused_and_writes_nothing(tmp_path):
    torch.set_num_threads(1)
    recipe = dataclasses.replace(_tiny_recipe(seed=3), steps=4, keep_steps=(3, 4))
    train_recipe(recipe=recipe, root=tmp_path / "dev", data=_tiny_data(), out=io.StringIO())
    info = pack_average(root=tmp_path / "dev", pack_dir=tmp_path / "out", part_mib=0.01)
    part = tmp_path / "out" / info["parts"][1]["file"]
    data = bytearray(part.read_bytes())
    data[10] ^= 0xFF
    part.write_bytes(bytes(data))
    with pytest.raises(PackError, match="does not match"):
        unpack_average(pack_dir=tmp_path / "out", root=tmp_path / "here")
    part.unlink()
    with pytest.raises(PackError, match="missing"):
        unpack_average(pack_dir=tmp_path / "out", root=tmp_path / "here")
    assert not (tmp_path / "here").exists()
    good = dict(info)
    for bad, match in (({**good, "parts": [{"file": "../../pack.json", "sha256": "0"}]}, "not a file of the pack"),
                       ({**good, "parts": [{"bytes": 1}]}, "lacks or mangles"),
                       ({**good, "side_files": [{"file": "notes.txt", "sha256": "0"}]}, "does not know"),
                       ([1, 2], "is not a")):
        (tmp_path / "out" / "pack.json").write_text(json.dumps(bad))
        with pytest.raises(PackError, match=match):
            unpack_average(pack_dir=tmp_path / "out", root=tmp_path / "here")
    assert not (tmp_path / "here").exists()
    (tmp_path / "out" / "pack.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(SystemExit) as e:
        main(["unpack", "--pack-dir", str(tmp_path / "out"), "--root", str(tmp_path / "here")])
    assert e.value.code == 2
    # a complete pack is not unpacked over a training run: its history and metrics would be overwritten
    info = pack_average(root=tmp_path / "dev", pack_dir=tmp_path / "out2")
    history = history_path(tmp_path / "dev" / "fork").read_bytes()
    with pytest.raises(PackError, match="holds a training run"):
        unpack_average(pack_dir=tmp_path / "out2", root=tmp_path / "dev")
    assert history_path(tmp_path / "dev" / "fork").read_bytes() == history
    (tmp_path / "mine" / "fork").mkdir(parents=True)
    history_path(tmp_path / "mine" / "fork").write_text("{}\n")
    with pytest.raises(PackError, match="is not this pack's fork_history.jsonl"):
        unpack_average(pack_dir=tmp_path / "out2", root=tmp_path / "mine")
    assert history_path(tmp_path / "mine" / "fork").read_text() == "{}\n"
    assert not (tmp_path / "mine" / "average.pt").exists()
    unpack_average(pack_dir=tmp_path / "out2", root=tmp_path / "again")
    assert unpack_average(pack_dir=tmp_path / "out2", root=tmp_path / "again").is_file()   # the same pack again
    with pytest.raises(PackError, match="cannot be read"):
        pack_average(root=tmp_path / "dev" / "fork", pack_dir=tmp_path / "x")
    shutil.copy(tmp_path / "dev" / "fork" / "checkpoint_step4.pt", tmp_path / "dev" / "fork" / "average.pt")
    with pytest.raises(PackError, match="not a weight-averaged"):
        pack_average(root=tmp_path / "dev" / "fork", pack_dir=tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_a_recipe_stopped_by_its_time_budget_goes_no_further_and_the_same_call_finishes_it_identically(tmp_path):
    """A budget that has run out stops the plain run before the fork exists, and the fork before any average is
    made; calling again continues from the saved checkpoints to the same average as one uninterrupted call."""
    torch.set_num_threads(1)
    recipe = dataclasses.replace(_tiny_recipe(seed=5), steps=4, keep_steps=(3, 4))
    data = _tiny_data()
    whole = train_recipe(recipe=recipe, root=tmp_path / "whole", data=data, out=io.StringIO())
    assert whole.finished and whole.step == 4

    root = tmp_path / "parts"
    spent = time.time() - 1.0   # a budget already used up: no G step starts
    res = train_recipe(recipe=recipe, root=root, data=data, stop_at=spent, out=io.StringIO())
    assert (res.finished, res.stage, res.step, res.average) == (False, "plain", 0, None)
    assert checkpoint_meta(checkpoint_path(root / "plain")).step == 0
    assert not (root / "fork").exists() and not (root / "average.pt").exists()
    # the plain run finished (as a call with budget left would): no fork is set up once the budget is out
    plain_cfg, fork_cfg = recipe_configs(recipe)
    train_run(run_dir=root / "plain", config=plain_cfg, resume=True, data=data, out=io.StringIO())
    res = train_recipe(recipe=recipe, root=root, data=data, stop_at=spent, out=io.StringIO())
    assert (res.finished, res.stage, res.step, res.average) == (False, "plain", 2, None)
    assert not (root / "fork").exists()
    # a fork set up inside its budget that ran out before its first step: the recipe resumes it, no step either
    train_run(run_dir=root / "fork", config=fork_cfg, resume=False, data=data, stop_at=spent, out=io.StringIO(),
              fork_from=checkpoint_path(root / "plain"))
    res = train_recipe(recipe=recipe, root=root, data=data, stop_at=spent, out=io.StringIO())
    assert (res.finished, res.stage, res.step, res.average) == (False, "fork", 2, None)
    assert checkpoint_meta(checkpoint_path(root / "fork")).step == 2 and not (root / "average.pt").exists()
    res = train_recipe(recipe=recipe, root=root, data=data, out=io.StringIO())
    assert res.finished and res.average == root / "average.pt"
    a = torch.load(whole.average, weights_only=True)["generator"]
    b = torch.load(res.average, weights_only=True)["generator"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_the_cli_exits_3_when_its_time_budget_stops_the_training(tmp_path, monkeypatch, capsys):
    import mien_training.gan.recipe as recipe_mod

    calls = {}

    def fake_train_recipe(*, recipe, root, device, stop_at):
        calls["stop_at"] = stop_at
        return recipe_mod.RecipeResult(plain_run=root / "plain", fork_run=root / "fork", average=None, kept=(),
                                       seconds=1.0, device=device, finished=False, stage="plain", step=17)

    monkeypatch.setattr(recipe_mod, "train_recipe", fake_train_recipe)
    t0 = time.time()
    code = main(["train", "--root", str(tmp_path / "r"), "--time-budget-s", "30", "--pack-dir", str(tmp_path / "p")])
    assert code == 3 and t0 + 30 <= calls["stop_at"] <= time.time() + 30
    assert "step 17 (of 2400)" in capsys.readouterr().out and not (tmp_path / "p").exists()
