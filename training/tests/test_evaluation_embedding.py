"""Embedding nets, triplet loss and threshold selection (mien_training.evaluation.embedding)."""

from __future__ import annotations

import numpy as np
import pytest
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


@pytest.fixture
def one_thread():
    """One torch thread: the CPU is shared with training jobs (oversubscribed threads crawl)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def test_embedding_net_learns_a_separable_toy_problem(one_thread):
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    n, r = 32, 16
    labels = np.repeat(np.arange(8), 4)
    patt = rng.normal(size=(8, 3, r, r))
    imgs = np.clip((patt[labels] + 0.3 * rng.normal(size=(n, 3, r, r))) * 40, -127, 127).astype(np.int8)
    net, hist = train_embedding(imgs, labels, config=EmbeddingConfig(steps=12, width=4, labels_per_batch=8,
                                                                     samples_per_label=4, lr=5e-3), log=lambda s: None)
    assert np.mean(hist[-4:]) < np.mean(hist[:4])
    with torch.no_grad():
        e = net(torch.from_numpy(imgs.astype(np.float32) / 127)).numpy()
    assert isinstance(net, EmbeddingNet) and np.allclose(np.linalg.norm(e, axis=1), 1, atol=1e-5)
    d = np.linalg.norm(e[:, None] - e[None], axis=2)
    same = labels[:, None] == labels[None]
    assert d[same].mean() < d[~same].mean()


def test_batch_all_loss_zero_when_separated_positive_when_mixed():
    from mien_training.evaluation.embedding import batch_all_triplet_loss

    lab = torch.tensor([0, 0, 1, 1])
    sep = torch.nn.functional.normalize(torch.tensor([[1.0, 0], [1, 0.01], [-1, 0], [-1, 0.01]]), dim=1)
    assert float(batch_all_triplet_loss(sep, lab, margin=0.2)) == 0.0
    assert float(batch_all_triplet_loss(sep[[0, 2, 1, 3]], lab, margin=0.2)) > 1.0


def _tiny_corpus(key: str):
    from types import SimpleNamespace

    tris = np.array([[0, 1, 2], [0, 2, 3]])
    tpl = np.array([[0.0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]])
    return SimpleNamespace(key=key, triangles=tris, template=tpl, region=4)


def _nets_state(key: str, setup) -> dict:
    from mien_training.evaluation.embedding import _cache_key

    state = {"keys": {}, "nets": {}, "thresholds": {}, "info": {}}
    for k, c in (("identity", setup.identity), ("expression", setup.expression)):
        state["keys"][k] = _cache_key(key, c)
        state["nets"][k] = EmbeddingNet(width=c.width, embed_dim=c.embed_dim).state_dict()
        state["thresholds"][k] = {"tau": 0.5}
    return state


def test_without_a_cache_the_shipped_nets_are_used_when_they_fit(tmp_path, monkeypatch):
    import mien_training.evaluation.embedding as E

    setup = E.EmbeddingSetup()
    shipped = tmp_path / "shipped.pt"
    torch.save(_nets_state("corpus-a", setup), shipped)

    def no_training(*a, **k):
        raise AssertionError("trained although the shipped nets fit")

    monkeypatch.setattr(E, "_train", no_training)
    emb = E.load_or_train_embeddings(_tiny_corpus("corpus-a"), setup=setup, cache=tmp_path / "none.pt",
                                     shipped=shipped, log=lambda m: None)
    assert set(emb.nets) == {"identity", "expression"} and emb.thresholds["identity"]["tau"] == 0.5
    assert emb.info["identity_origin"] == f"shipped {shipped}"
    # nets for another corpus are retrained, not used
    trained = []

    def fake_train(corpus, renderer, *, configs, keys, cache, state, log):
        trained.extend(configs)
        fresh = _nets_state(corpus.key, setup)
        return {**fresh, "info": {k + "_origin": f"trained {cache}" for k in configs}}

    monkeypatch.setattr(E, "_train", fake_train)
    emb = E.load_or_train_embeddings(_tiny_corpus("corpus-b"), setup=setup, cache=tmp_path / "none.pt",
                                     shipped=shipped, log=lambda m: None)
    assert sorted(trained) == ["expression", "identity"]


def test_the_shipped_nets_are_for_the_corpus_and_configs_of_this_checkout():
    from mien_training.evaluation.embedding import SHIPPED, EmbeddingSetup, _cache_key

    if not SHIPPED.is_file():
        pytest.skip(f"{SHIPPED} is not in this checkout")
    state = torch.load(SHIPPED, map_location="cpu", weights_only=True)   # no pickled code
    setup = EmbeddingSetup()
    key = "corpus-6540368db0e23309"   # the corpus the shipped nets were trained on (training/reports/gan_output_subspace.json)
    for k, c in (("identity", setup.identity), ("expression", setup.expression)):
        assert state["keys"][k] == _cache_key(key, c), (
            f"{SHIPPED}: the {k} net was trained for another config or corpus; retrain "
            "(python -m mien_training.evaluation.embedding --retrain) and ship the new cache file")
        net = EmbeddingNet(width=c.width, embed_dim=c.embed_dim)
        net.load_state_dict(state["nets"][k])
        assert 0 < state["thresholds"][k]["tau"] < 2
