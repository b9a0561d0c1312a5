"""The GAN trainer's device option (``gan.train --device``, ``gan/random_draws.py``): the random draws stay
on one CPU generator whatever the device, so the stream is the same on every device; a GPU-trained
checkpoint holds CPU tensors and resumes on the CPU. The CUDA tests skip where torch sees no CUDA device
(this project's CI machines have none; they run on a machine of the device tool)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from mien_training.gan.checkpoint import load_checkpoint
from mien_training.gan.random_draws import rand_on, randn_on
from mien_training.gan.train import run
from test_gan_model import _tiny_config, _tiny_data

needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(),
                                reason="no CUDA device visible to torch: the GPU path of gan.train is checked on a "
                                       "machine with one (pytest tests/test_gan_device.py there)")


def test_draws_come_from_the_generator_in_the_same_order_as_plain_torch_calls():
    a, b = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    x = randn_on((3, 4), generator=a, dtype=torch.float32, device="cpu")
    u = rand_on((2, 1, 1, 1), generator=a, dtype=torch.bfloat16, device=torch.device("cpu"))
    assert torch.equal(x, torch.randn(3, 4, generator=b)) and x.device.type == "cpu"
    assert torch.equal(u, torch.rand(2, 1, 1, 1, generator=b, dtype=torch.bfloat16)) and u.dtype == torch.bfloat16
    assert torch.equal(a.get_state(), b.get_state())


def test_the_cli_refuses_a_cuda_device_that_torch_cannot_see(tmp_path, monkeypatch):
    from mien_training.gan import train

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(SystemExit) as e:
        train.main(["--run", str(tmp_path / "r"), "--device", "cuda"])
    assert e.value.code == 2 and not (tmp_path / "r").exists()
    for bad in ("no-such-device", "meta"):
        with pytest.raises(SystemExit) as e:
            train.main(["--run", str(tmp_path / "r"), "--device", bad])
        assert e.value.code == 2
    assert train.training_device_arg("cpu") == "cpu"
    from mien_training.gan import recipe
    with pytest.raises(SystemExit) as e:
        recipe.main(["train", "--root", str(tmp_path / "rr"), "--device", "cuda"])
    assert e.value.code == 2 and not (tmp_path / "rr").exists()


@needs_cuda
def test_a_run_on_cuda_draws_the_cpu_stream_and_resumes_on_the_cpu(tmp_path):
    torch.set_num_threads(1)
    data = _tiny_data()
    cfg = dataclasses.replace(_tiny_config(steps=2, pair=1.0, cutout=6),
                              generator=dataclasses.replace(_tiny_config().generator,
                                                            output_subspace_tolerance_mm=0.5))
    cpu = run(run_dir=tmp_path / "cpu", config=cfg, resume=False, data=data)
    gpu = run(run_dir=tmp_path / "gpu", config=cfg, resume=False, data=data, device="cuda")
    assert gpu.G.fc2.weight.device.type == "cuda" and gpu.G.output_basis.device.type == "cuda"
    # the same random numbers were drawn (the generator's state), the arithmetic differs a little
    assert torch.equal(cpu.gen.get_state(), gpu.gen.get_state())
    for (k, x), y in zip(cpu.G.state_dict().items(), gpu.G.state_dict().values()):
        assert torch.allclose(x, y.cpu(), atol=1e-3, rtol=1e-3), k
    payload, meta = load_checkpoint(tmp_path / "gpu")

    def devices(tree):
        if isinstance(tree, torch.Tensor):
            return {tree.device.type}
        if isinstance(tree, dict):
            return set().union(*map(devices, tree.values())) if tree else set()
        if isinstance(tree, (list, tuple)):
            return set().union(*map(devices, tree)) if tree else set()
        return set()
    raw = torch.load(tmp_path / "gpu" / "checkpoint.pt", weights_only=True)   # no map_location: as written
    assert devices(raw) == {"cpu"} and meta.step == 2
    # resumed on the CPU, it goes on
    more = run(run_dir=tmp_path / "gpu", config=dataclasses.replace(cfg, optim=dataclasses.replace(cfg.optim, steps=3)),
               resume=True, data=data)
    assert more.step == 3 and more.G.fc2.weight.device.type == "cpu"
    assert all(torch.isfinite(p).all() for p in more.G.parameters())
