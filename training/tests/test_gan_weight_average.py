"""gan.weight_average: the element-wise mean of one run's generators; refuses other runs; not resumable."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from mien_training.gan.checkpoint import load_checkpoint, load_generator
from mien_training.gan.train import Trainer, run
from mien_training.gan.weight_average import AVERAGED_FROM, AverageError, average_checkpoints, main
from test_gan_model import _tiny_config, _tiny_data


def _two_checkpoints(tmp_path):
    torch.set_num_threads(1)
    data = _tiny_data()
    cfg = _tiny_config(steps=3)
    cfg = dataclasses.replace(cfg, optim=dataclasses.replace(cfg.optim, keep_steps=(1, 3)))
    run(run_dir=tmp_path / "r", config=cfg, resume=False, data=data)
    return data, tmp_path / "r" / "checkpoint_step1.pt", tmp_path / "r" / "checkpoint_step3.pt"


def test_the_average_is_the_mean_of_the_parameters_and_keeps_the_buffers(tmp_path):
    data, a, b = _two_checkpoints(tmp_path)
    out = average_checkpoints([a, b], out=tmp_path / "avg.pt")
    ga, gb = load_checkpoint(a)[0]["generator"], load_checkpoint(b)[0]["generator"]
    payload, meta = load_checkpoint(out)
    assert meta.step == 3 and [s["step"] for s in payload[AVERAGED_FROM]] == [1, 3]
    for k, v in payload["generator"].items():
        if k == "reference":
            assert torch.equal(v, ga[k])
        else:
            assert not torch.equal(ga[k], gb[k])          # the two steps differ, so the test can fail
            assert torch.allclose(v, (ga[k] + gb[k]) / 2, atol=1e-7)
    g, _ = load_generator(out)                            # an evaluable generator
    codes = g.sample_codes(batch=2)
    with torch.no_grad():
        assert torch.isfinite(g(**codes)).all()
    # generator only: neither resumable nor forkable, with a clear message
    tr = Trainer(config=_tiny_config(steps=4), data=data, fit_output_subspace=False)
    with pytest.raises(ValueError, match="generator only"):
        tr.load(out, fork=True)


def test_checkpoints_of_another_run_are_refused(tmp_path):
    _, a, _ = _two_checkpoints(tmp_path)
    other = _tiny_config(steps=1)
    other = dataclasses.replace(other, optim=dataclasses.replace(other.optim, seed=7))
    run(run_dir=tmp_path / "o", config=other, resume=False, data=_tiny_data())
    with pytest.raises(AverageError, match="fixed label codes"):
        average_checkpoints([a, tmp_path / "o" / "checkpoint.pt"], out=tmp_path / "x.pt")
    with pytest.raises(AverageError, match="at least two"):
        average_checkpoints([a], out=tmp_path / "x.pt")
    with pytest.raises(SystemExit):                       # the CLI shows the reason, no traceback
        main([str(a), str(tmp_path / "o" / "checkpoint.pt"), "--out", str(tmp_path / "x.pt")])
    assert not (tmp_path / "x.pt").exists()
    # a corrupt file: a clear CLI error, not a traceback
    (tmp_path / "broken.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(SystemExit) as e:
        main([str(a), str(tmp_path / "broken.pt"), "--out", str(tmp_path / "x.pt")])
    assert e.value.code == 2
    # --out may not be one of the sources (it would overwrite a checkpoint), nor may a source be an average
    before = a.read_bytes()
    with pytest.raises(AverageError, match="would be overwritten"):
        average_checkpoints([a, tmp_path / "r" / "checkpoint_step3.pt"], out=a)
    assert a.read_bytes() == before
    avg = average_checkpoints([a, tmp_path / "r" / "checkpoint_step3.pt"], out=tmp_path / "avg.pt")
    with pytest.raises(AverageError, match="itself an average"):
        average_checkpoints([avg, a], out=tmp_path / "y.pt")
