"""gan.loss_balance_report: per-term generator gradients at a checkpoint (on the tiny synthetic GAN)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from test_gan_model import _tiny_config, _tiny_data
from mien_training.gan.loss_balance_report import render, term_gradients
from mien_training.gan.train import Trainer


def _trainer() -> Trainer:
    torch.set_num_threads(1)
    tr = Trainer(config=_tiny_config(pair=1.0), data=_tiny_data())
    tr.train_step()          # a trained critic, so that every term has a gradient
    return tr


def _by_key(terms):
    return {(t.phase, t.term): t for t in terms}


def test_terms_cover_the_loss_and_leave_the_networks_unchanged():
    tr = _trainer()
    before = {k: v.clone() for k, v in {**tr.G.state_dict(), **tr.D.state_dict()}.items()}
    terms = _by_key(term_gradients(tr, batches=2))
    for k, v in {**tr.G.state_dict(), **tr.D.state_dict()}.items():
        assert torch.equal(v, before[k]), k
    assert all(p.requires_grad for p in tr.D.parameters())
    assert {p for p, _ in terms} == set(tr.heads)
    # the identity phase's pairs share expression or viseme codes: their feature terms, no identity one
    names = {t for p, t in terms if p == "identity"}
    assert names == {"adversarial", "classification", "laplacian", "feature_expression", "feature_viseme", "side_pair"}
    for t in terms.values():
        assert t.grad_norm > 0 and 0 < t.share and -1 <= t.cos_total <= 1


def test_a_weight_scales_its_term_and_zero_removes_its_pull():
    tr = _trainer()
    base = _by_key(term_gradients(tr, batches=2))
    # same networks, same (re-seeded) batches, other weights
    tr.loss_cfg = dataclasses.replace(tr.loss_cfg, lambda_4=2 * tr.loss_cfg.lambda_4, lambda_2_identity=0.0)
    scaled = _by_key(term_gradients(tr, batches=2))
    k = ("expression", "laplacian")
    assert scaled[k].value == pytest.approx(2 * base[k].value, rel=1e-6)
    assert scaled[k].grad_norm == pytest.approx(2 * base[k].grad_norm, rel=1e-6)
    cls = scaled[("identity", "classification")]
    assert cls.value == 0 and cls.grad_norm == 0 and cls.cos_total == 0
    assert base[("identity", "classification")].grad_norm > 0
    assert scaled[("expression", "classification")].grad_norm == pytest.approx(
        base[("expression", "classification")].grad_norm, rel=1e-6)


def test_render_names_every_row():
    tr = _trainer()
    terms = term_gradients(tr, batches=1)
    md = render({"command": "cmd", "finished": "now", "threads": 1, "batches": 1, "batch": 8,
                 "checkpoints": [{"checkpoint": "c.pt", "step": 1, "weights": {"lambda_1": 1.0},
                                  "terms": [dataclasses.asdict(t) for t in terms]}]})
    assert md.count("\n| identity |") == sum(t.phase == "identity" for t in terms)
    assert "## `c.pt` (step 1)" in md
