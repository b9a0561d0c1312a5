"""Fast unit tests of the multilinear autoencoder (synthetic tensors, tiny networks)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mien_training.mae.losses import LatentBank, generative_loss, latent_loss  # noqa: E402
from mien_training.mae import HeightmapEncoder, MultilinearAutoencoder, MultilinearDecoder, hosvd_init  # noqa: E402
from mien_training.mae.fitting import MultilinearFitter  # noqa: E402
from mien_training.mae.train import load_checkpoint, save_checkpoint, TrainConfig  # noqa: E402

torch.set_num_threads(2)


def synthetic_tensor(n_id=6, n_exp=5, n=40, seed=0):
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(n, 3)) * 50
    ids = rng.normal(size=(n_id, n, 3)) * 5
    exps = rng.normal(size=(n_exp, n, 3)) * 3
    inter = rng.normal(size=(n_id, n_exp, n, 3)) * 0.5
    return (base + ids[:, None] + exps[None, :] + inter).astype(np.float32)


@pytest.mark.parametrize("dims", [(6, 5, 200), (4, 3, 8)])
def test_decoder_from_hosvd_reproduces_hosvd_reconstruction(dims):
    t = synthetic_tensor()
    d_id, d_exp, rank = dims
    init = hosvd_init(t, d_id=d_id, d_exp=d_exp, rank=rank)
    dec = MultilinearDecoder.from_hosvd(init)
    ref = init.reconstruct()  # (n_id, n_exp, 3n)
    with torch.no_grad():
        for i in range(t.shape[0]):
            out = dec(torch.as_tensor(np.repeat(init.id_factor[i:i + 1], t.shape[1], 0), dtype=torch.float32),
                      torch.as_tensor(init.exp_factor, dtype=torch.float32))
            np.testing.assert_allclose(out.reshape(t.shape[1], -1).numpy(), ref[i], atol=1e-3)
    if dims[0] == t.shape[0] and dims[1] == t.shape[1]:
        # full ranks: HOSVD is exact
        np.testing.assert_allclose(ref.reshape(t.shape), t, atol=1e-3)


def test_unit_code_hosvd_same_reconstruction_unit_codes():
    t = synthetic_tensor()
    a = hosvd_init(t, d_id=4, d_exp=3, rank=50)
    b = hosvd_init(t, d_id=4, d_exp=3, rank=50, unit_codes=True)
    np.testing.assert_allclose(a.reconstruct(), b.reconstruct(), atol=1e-6)
    np.testing.assert_allclose((b.id_factor**2).mean(0), 1.0, atol=1e-9)


def test_fitter_recovers_codes_of_model_samples():
    t = synthetic_tensor()
    init = hosvd_init(t, d_id=4, d_exp=3, rank=60, unit_codes=True)
    x = init.reconstruct().reshape(-1, t.shape[2] * 3)
    fit = MultilinearFitter(init.mean, init.basis, init.core)
    n_id, n_exp = t.shape[:2]
    wi0 = np.zeros((len(x), 4))
    we0 = np.tile(init.exp_factor[0], (len(x), 1))
    a, b = fit.fit(x, w_id0=wi0, w_exp0=np.tile(init.exp_factor, (n_id, 1)), iters=2)
    assert float(fit.residual_error(x, a, b).max()) < 1e-6  # exact from the true expression codes
    a, b = fit.fit_multistart(x, starts_exp=init.exp_factor, iters=5)
    assert float(fit.residual_error(x, a, b).max()) < 1e-6  # multi-start finds them


def tiny_mae(d_id=3, d_exp=2, n=30, rank=8):
    t = synthetic_tensor(n_id=4, n_exp=3, n=n)
    init = hosvd_init(t, d_id=d_id, d_exp=d_exp, rank=rank, unit_codes=True)
    dec = MultilinearDecoder.from_hosvd(init)
    enc = HeightmapEncoder(d_id=d_id, d_exp=d_exp, width=4, hidden=16, input_pool=2)
    return MultilinearAutoencoder(enc, dec), t


def test_one_training_step_decreases_loss():
    torch.manual_seed(0)
    model, t = tiny_mae()
    x = torch.rand(8, 1, 32, 32)
    target = torch.as_tensor(t.reshape(-1, t.shape[2], 3)[:8])
    opt = torch.optim.SGD(model.parameters(), lr=1e-4)

    def loss_fn():
        pred, a, b = model(x)
        return generative_loss(pred, target)

    model.train()
    l0 = loss_fn()
    opt.zero_grad()
    l0.backward()
    opt.step()
    with torch.no_grad():
        l1 = loss_fn()
    assert float(l1) < float(l0)


def test_latent_loss_zero_when_same_label_codes_coincide():
    labels = {"identity": torch.tensor([0, 0, 1, 1, -1]), "expression": torch.tensor([2, 2, 2, -1, 0])}
    wi = torch.tensor([[1.0, 2.0], [1.0, 2.0], [3.0, -1.0], [3.0, -1.0], [9.0, 9.0]])
    we = torch.tensor([[0.5], [0.5], [0.5], [7.0], [1.0]])
    loss, val = latent_loss({"identity": wi, "expression": we}, labels)
    assert float(loss) == pytest.approx(0.0, abs=1e-7) and float(val) == pytest.approx(0.0, abs=1e-7)
    wi2 = wi.clone()
    wi2[1, 0] += 1.0
    loss2, val2 = latent_loss({"identity": wi2, "expression": we}, labels)
    assert float(val2) > 0 and float(loss2) > 0


def test_latent_loss_bank_matches_eq_3_7_and_gradient_eq_3_9():
    torch.manual_seed(0)
    n, d = 12, 3
    lab = torch.tensor([0, 0, 0, 1, 1, 1, 1, 2, 2, -1, -1, 0])
    codes = torch.randn(n, d)
    bank = LatentBank(labels={"identity": lab}, dims={"identity": d})
    bank.codes["identity"] = codes.clone()
    batch = torch.tensor([0, 4, 7, 9])
    w = codes[batch].clone().requires_grad_(True)
    loss, val = latent_loss({"identity": w}, {"identity": lab[batch]}, bank)
    # eq. 3.7 by brute force over the whole "training set"
    ref = []
    for k, i in enumerate(batch.tolist()):
        if lab[i] < 0:
            continue
        grp = codes[lab == lab[i]]
        ref.append(((codes[i] - grp) ** 2).sum(1).mean())
    assert float(val) == pytest.approx(float(torch.stack(ref).mean()), rel=1e-5)
    loss.backward()
    m = len(ref)
    for k, i in enumerate(batch.tolist()):
        if lab[i] < 0:
            assert torch.allclose(w.grad[k], torch.zeros(d))
            continue
        mu = codes[lab == lab[i]].mean(0)
        np.testing.assert_allclose(w.grad[k].numpy(), (4.0 * (codes[i] - mu) / m).numpy(), atol=1e-5)


def test_checkpoint_save_resume_round_trip(tmp_path):
    torch.manual_seed(0)
    model, t = tiny_mae()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    x = torch.rand(4, 1, 32, 32)
    pred, _, _ = model(x)
    pred.pow(2).mean().backward()
    opt.step()
    bank = LatentBank(labels={"identity": torch.tensor([0, 1, -1])}, dims={"identity": 3})
    bank.codes["identity"] = torch.randn(3, 3)
    cfg = TrainConfig(run_dir=tmp_path, d_id=3, rank=8)
    p = tmp_path / "last.pt"
    save_checkpoint(p, model=model, opt=opt, stage="finetune", step=17, cfg=cfg, bank=bank, history=[{"a": 1}],
                    rng_state=None, stage_elapsed=12.5)
    st = load_checkpoint(p)
    model2, _ = tiny_mae()
    model2.load_state_dict(st["model"])
    opt2 = torch.optim.Adam(model2.parameters(), lr=1e-3)
    opt2.load_state_dict(st["opt"])
    for (k, v), (k2, v2) in zip(model.state_dict().items(), model2.state_dict().items()):
        assert k == k2 and torch.equal(v, v2)
    s1 = opt.state_dict()["state"]
    s2 = opt2.state_dict()["state"]
    assert s1.keys() == s2.keys() and all(torch.equal(s1[k]["exp_avg"], s2[k]["exp_avg"]) for k in s1)
    assert st["stage"] == "finetune" and st["step"] == 17 and st["stage_elapsed"] == 12.5
    assert torch.equal(st["bank"]["identity"], bank.codes["identity"])
    model.eval(); model2.eval()
    with torch.no_grad():
        assert torch.equal(model(x)[0], model2(x)[0])


def test_train_interrupt_and_resume_on_small_corpus(tmp_path, ict_path):
    """End-to-end: stage 1 + 2 on the tiny corpus, interrupted by a time limit and resumed."""
    from mien_training.mae.train import TrainConfig, load_trained, train
    cfg = TrainConfig(run_dir=tmp_path / "run", d_id=3, rank=80, width=4, pool_copies=2, batch_size=4,
                      pretrain_steps=6, finetune_steps=4, log_every=2, small=True, checkpoint_every_s=0.0)
    train(cfg, max_seconds=0.0)                      # stops right after setup, checkpoint written
    st = load_checkpoint(cfg.run_dir / "last.pt")
    assert st["stage"] == "pretrain" and st["step"] == 0
    train(cfg, resume=True)
    st = load_checkpoint(cfg.run_dir / "last.pt")
    assert st["stage"] == "done" and st["step"] == 4
    assert [h["step"] for h in st["history"] if h.get("stage") == "pretrain"][-1] == 6
    model, final = load_trained(cfg.run_dir)
    assert final["heightmap"]["resolution"] == 128
