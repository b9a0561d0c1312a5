"""Embedding nets, triplet loss and threshold selection (mien_training.evaluation.embedding)."""

from __future__ import annotations

import numpy as np
import torch

from mien_training.evaluation.embedding import (EmbeddingConfig, EmbeddingNet, batch_hard_triplet_loss,
                                                choose_threshold, train_embedding)


def test_triplet_loss_zero_when_separated_positive_when_mixed():
    lab = torch.tensor([0, 0, 1, 1])
    sep = torch.nn.functional.normalize(torch.tensor([[1.0, 0], [1, 0.01], [-1, 0], [-1, 0.01]]), dim=1)
    assert float(batch_hard_triplet_loss(sep, lab, margin=0.2)) == 0.0
    mixed = sep[[0, 2, 1, 3]]
    assert float(batch_hard_triplet_loss(mixed, lab, margin=0.2)) > 1.0


def test_threshold_respects_far_and_maximises_accuracy():
    rng = np.random.default_rng(0)
    pos, neg = rng.normal(0.3, 0.05, 2000), rng.normal(0.7, 0.05, 2000)
    t = choose_threshold(pos, neg, max_far=0.10)
    assert t["far"] < 0.10 and t["accuracy"] > 0.99 and 0.4 < t["tau"] < 0.6
    pos2, neg2 = rng.normal(0.5, 0.1, 2000), rng.normal(0.6, 0.1, 2000)     # overlapping: FAR binds
    t2 = choose_threshold(pos2, neg2, max_far=0.10)
    assert t2["far"] < 0.10 and abs(t2["accuracy"] - 0.5 * ((pos2 < t2["tau"]).mean() + 1 - (neg2 < t2["tau"]).mean())) < 1e-9


def test_embedding_net_learns_a_separable_toy_problem():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    n, r = 64, 16
    labels = np.repeat(np.arange(8), 8)
    patt = rng.normal(size=(8, 3, r, r))
    imgs = np.clip((patt[labels] + 0.3 * rng.normal(size=(n, 3, r, r))) * 40, -127, 127).astype(np.int8)
    net, hist = train_embedding(imgs, labels, config=EmbeddingConfig(steps=30, width=4, labels_per_batch=8,
                                                                     samples_per_label=4, lr=3e-3), log=lambda s: None)
    assert np.mean(hist[-10:]) < np.mean(hist[:5])
    with torch.no_grad():
        e = net(torch.from_numpy(imgs.astype(np.float32) / 127)).numpy()
    assert isinstance(net, EmbeddingNet) and np.allclose(np.linalg.norm(e, axis=1), 1, atol=1e-5)
    d = np.linalg.norm(e[:, None] - e[None], axis=2)
    same = labels[:, None] == labels[None]
    assert d[same].mean() < d[~same].mean()
