"""Identity and expression embedding networks (thesis §5.4.3, App. A.2; Donahue et al. 2018).

Objective: two networks map a normal-direction render of a face (``evaluation.render``) to a
unit-norm embedding (128-d) such that renders of the same identity (resp. the same
expression) are close. Trained with the triplet loss (Schroff et al. 2015) in its batch-hard
form (Hermans et al. 2017): batches of P labels x K renders, loss
``mean_a relu(max_p d(a, p) - min_n d(a, n) + margin)`` with Euclidean d on the unit sphere.
Two renders are judged "same" when ``d < tau``; tau is chosen on a validation set of equal
numbers of positive and negative pairs so that it maximises accuracy with a false
acceptance rate (negatives accepted) < 10% (App. A.2).

Shapes/units: renders (B, 3, R, R) float32 (normal xyz); embeddings (B, 128) float32;
distances dimensionless in [0, 2].

Deviations from App. A.2 (CPU budget, stated in the report): R = 96 instead of 224 and a
ResNet-18 layout (BasicBlocks [2, 2, 2, 2]) at a quarter of its width (16-32-64-128
channels) instead of the full ResNet-18; a fixed number of steps on the corpus' training
identities. Labels: identity = the corpus identity id (200 training identities);
expression = the corpus expression label (92 classes: 25 tensor expressions = neutral + 6
emotions x 4 intensities, 53 single ARKit units, 14 visemes). The thesis used the 7 basic
emotions, the only expression labels of its data; here every model's expression codes span
units, visemes and their mixtures, so an embedding trained on 7 coarse classes would call
two different mouth shapes "same". The fine label space is the closest we have to
"perceived as the same expression" across identities. Unlabelled mixtures are not used.

Validation pairs: from the val and test identities only (never seen in training): identity
positives = two renders of the same identity (any expressions, mixtures included),
negatives = different identities; expression positives = the same label on two different
identities, negatives = different labels (any identities).

``python -m mien_training.evaluation.embedding`` trains both nets and caches them (keyed by
corpus) in ``training/runs/eval/embeddings.pt``; ``load_or_train_embeddings`` reuses it.
Without a cache it takes the nets the project ships, ``training/eval_nets/embeddings.pt``
(:data:`SHIPPED`, the cache file of 2026-12-21, read with ``weights_only=True``), when they are for
this corpus and config: nets retrained on another machine are not the same nets (the training is
not bit-reproducible across CPUs and thread counts; measured: the MAE's Dec-Id 63.1% under one
pair, 69.5% under another), so the shipped pair keeps Dec-Id / Dec-Exp comparable across sessions.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from .render import RenderConfig, make_renderer, render_batch

__all__ = ["EmbeddingConfig", "EmbeddingNet", "Embedder", "batch_hard_triplet_loss", "choose_threshold",
           "train_embedding", "load_or_train_embeddings", "DEFAULT_CACHE", "EmbeddingSetup", "batch_all_triplet_loss", "corpus_renders"]

TRAINING_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CACHE = TRAINING_ROOT / "runs" / "eval" / "embeddings.pt"
SHIPPED = TRAINING_ROOT / "eval_nets" / "embeddings.pt"
FORMAT = 1


@dataclass(frozen=True, kw_only=True)
class EmbeddingConfig:
    resolution: int = 96
    width: int = 16                  # ResNet-18 base width is 64
    embed_dim: int = 128
    steps: int = 2000
    labels_per_batch: int = 16       # P
    samples_per_label: int = 4       # K
    margin: float = 0.2
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0
    val_pairs: int = 3000            # per class (positive / negative)
    max_far: float = 0.10
    mining: str = "hard"             # "hard": batch-hard; "all": mean over the active triplets of the batch
    softmax_weight: float = 0.0      # > 0: auxiliary cross-entropy of a linear head on the embedding (ours)


class _Block(nn.Module):
    def __init__(self, i: int, o: int, stride: int) -> None:
        super().__init__()
        self.c1 = nn.Conv2d(i, o, 3, stride, 1, bias=False)
        self.b1 = nn.BatchNorm2d(o)
        self.c2 = nn.Conv2d(o, o, 3, 1, 1, bias=False)
        self.b2 = nn.BatchNorm2d(o)
        self.skip = (nn.Sequential(nn.Conv2d(i, o, 1, stride, bias=False), nn.BatchNorm2d(o))
                     if stride != 1 or i != o else nn.Identity())

    def forward(self, x):
        y = torch.relu(self.b1(self.c1(x)))
        return torch.relu(self.b2(self.c2(y)) + self.skip(x))


class EmbeddingNet(nn.Module):
    """ResNet-18 layout (7x7/2 stem, max-pool, 4 stages of 2 BasicBlocks), ``width`` base
    channels, global average pool, linear to ``embed_dim``, L2-normalised."""

    def __init__(self, *, width: int = 16, embed_dim: int = 128) -> None:
        super().__init__()
        w = width
        self.stem = nn.Sequential(nn.Conv2d(3, w, 7, 2, 3, bias=False), nn.BatchNorm2d(w), nn.ReLU(inplace=True),
                                  nn.MaxPool2d(3, 2, 1))
        chans = [w, 2 * w, 4 * w, 8 * w]
        layers, c = [], w
        for k, o in enumerate(chans):
            layers += [_Block(c, o, 1 if k == 0 else 2), _Block(o, o, 1)]
            c = o
        self.body = nn.Sequential(*layers)
        self.fc = nn.Linear(c, embed_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.body(self.stem(x)).mean(dim=(2, 3))
        return nn.functional.normalize(self.fc(h), dim=1)


def batch_all_triplet_loss(emb: torch.Tensor, labels: torch.Tensor, *, margin: float) -> torch.Tensor:
    """Batch-all triplet loss: mean of relu(d(a, p) - d(a, n) + margin) over the triplets of the
    batch with a positive loss (Hermans et al. 2017, "BA+"); does not collapse like batch-hard
    can when the classes are hard to separate."""
    d = torch.cdist(emb, emb)
    same = labels[:, None] == labels[None, :]
    eye = torch.eye(len(labels), dtype=torch.bool, device=emb.device)
    valid = (same & ~eye)[:, :, None] & (~same)[:, None, :]
    t = torch.relu(d[:, :, None] - d[:, None, :] + margin) * valid
    active = (t > 1e-12).sum()
    return t.sum() / active.clamp(min=1)


def batch_hard_triplet_loss(emb: torch.Tensor, labels: torch.Tensor, *, margin: float) -> torch.Tensor:
    """Batch-hard triplet loss (Hermans et al. 2017) on embeddings (B, d) with labels (B,)."""
    d = torch.cdist(emb, emb)
    same = labels[:, None] == labels[None, :]
    eye = torch.eye(len(labels), dtype=torch.bool, device=emb.device)
    pos = torch.where(same & ~eye, d, torch.zeros_like(d)).max(1).values
    neg = torch.where(~same, d, torch.full_like(d, 1e6)).min(1).values
    return torch.relu(pos - neg + margin).mean()


def choose_threshold(pos: np.ndarray, neg: np.ndarray, *, max_far: float = 0.10) -> dict:
    """tau maximising accuracy on equal-sized positive / negative distance sets with
    FAR = P(neg < tau) < max_far. Returns tau, accuracy, far, frr."""
    pos = np.sort(np.asarray(pos, np.float64))
    neg = np.sort(np.asarray(neg, np.float64))
    cand = np.unique(np.concatenate([pos, neg, [0.0]]))
    cand = np.concatenate([cand, [cand[-1] + 1e-6]])
    best = None
    for t in cand:
        far = np.searchsorted(neg, t, side="left") / len(neg)        # neg strictly below t accepted
        if far >= max_far:
            continue
        tar = np.searchsorted(pos, t, side="left") / len(pos)
        acc = 0.5 * (tar + 1.0 - far)
        if best is None or acc > best["accuracy"]:
            best = {"tau": float(t), "accuracy": float(acc), "far": float(far), "frr": float(1.0 - tar)}
    return best if best is not None else {"tau": 0.0, "accuracy": 0.5, "far": 0.0, "frr": 1.0}


def _pk_batch(rng: np.random.Generator, by_label: list[np.ndarray], *, p: int, k: int) -> np.ndarray:
    labs = rng.choice(len(by_label), size=min(p, len(by_label)), replace=False)
    return np.concatenate([rng.choice(by_label[l], size=k, replace=len(by_label[l]) < k) for l in labs])


def _augment(x: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    dx, dy = (int(v) for v in rng.integers(-2, 3, 2))
    x = torch.roll(x, shifts=(dy, dx), dims=(2, 3))
    return x + 0.02 * torch.randn_like(x) * (x.abs().sum(1, keepdim=True) > 0)


def train_embedding(images: np.ndarray, labels: np.ndarray, *, config: EmbeddingConfig, log=print) -> tuple[EmbeddingNet, list]:
    """Train one net on int8-quantised renders (N, 3, R, R) (value = normal * 127) with labels (N,)."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    net = EmbeddingNet(width=config.width, embed_dim=config.embed_dim)
    uniq, lab_idx = np.unique(labels, return_inverse=True)
    head = nn.Linear(config.embed_dim, len(uniq)) if config.softmax_weight > 0 else None
    params = list(net.parameters()) + (list(head.parameters()) if head is not None else [])
    opt = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
    by_label = [np.nonzero(lab_idx == u)[0] for u in range(len(uniq))]
    by_label = [b for b in by_label if len(b) >= 2]
    triplet = batch_all_triplet_loss if config.mining == "all" else batch_hard_triplet_loss
    hist = []
    net.train()
    t0 = time.time()
    for step in range(config.steps):
        for g in opt.param_groups:
            g["lr"] = config.lr * 0.5 * (1 + np.cos(np.pi * step / config.steps))
        idx = _pk_batch(rng, by_label, p=config.labels_per_batch, k=config.samples_per_label)
        xb = _augment(torch.from_numpy(images[idx].astype(np.float32) / 127.0), rng)
        yb = torch.as_tensor(lab_idx[idx])
        e = net(xb)
        loss = triplet(e, yb, margin=config.margin)
        if head is not None:
            loss = loss + config.softmax_weight * nn.functional.cross_entropy(head(e) * 16.0, yb)
        opt.zero_grad()
        loss.backward()
        opt.step()
        hist.append(float(loss.detach()))
        if (step + 1) % 100 == 0:
            log(f"  step {step + 1}/{config.steps} loss {np.mean(hist[-100:]):.4f} ({time.time() - t0:.0f}s)")
    net.eval()
    return net, hist


@torch.no_grad()
def _embed_images(net: EmbeddingNet, images: np.ndarray, *, batch: int = 256) -> np.ndarray:
    net.eval()
    out = [net(torch.from_numpy(images[s:s + batch].astype(np.float32) / (127.0 if images.dtype == np.int8 else 1.0))).numpy()
           for s in range(0, len(images), batch)]
    return np.concatenate(out) if out else np.zeros((0, net.fc.out_features), np.float32)


def _pairs(rng, n_pairs: int, groups: np.ndarray, *, positive: bool, other: np.ndarray | None = None) -> np.ndarray:
    """Random index pairs with equal (positive) / different (negative) ``groups``; positives
    additionally with different ``other`` (e.g. identity) when given."""
    out = []
    n = len(groups)
    while len(out) < n_pairs:
        a = rng.integers(0, n, 4 * n_pairs)
        b = rng.integers(0, n, 4 * n_pairs)
        ok = (groups[a] == groups[b]) if positive else (groups[a] != groups[b])
        ok &= a != b
        if positive and other is not None:
            ok &= other[a] != other[b]
        out.extend(zip(a[ok].tolist(), b[ok].tolist()))
    return np.asarray(out[:n_pairs])


def validation_threshold(emb: np.ndarray, groups: np.ndarray, *, rng, n_pairs: int, max_far: float,
                         other: np.ndarray | None = None) -> dict:
    pp = _pairs(rng, n_pairs, groups, positive=True, other=other)
    nn_ = _pairs(rng, n_pairs, groups, positive=False)
    dp = np.linalg.norm(emb[pp[:, 0]] - emb[pp[:, 1]], axis=1)
    dn = np.linalg.norm(emb[nn_[:, 0]] - emb[nn_[:, 1]], axis=1)
    res = choose_threshold(dp, dn, max_far=max_far)
    res.update(pairs_positive=int(len(dp)), pairs_negative=int(len(dn)),
               mean_distance_positive=float(dp.mean()), mean_distance_negative=float(dn.mean()))
    return res


@dataclass(kw_only=True)
class Embedder:
    """Both trained nets with their renderer and thresholds."""

    renderer: object
    nets: dict                       # "identity" | "expression" -> EmbeddingNet
    thresholds: dict                 # name -> choose_threshold() dict (+ pair counts)
    info: dict = field(default_factory=dict)

    def embed(self, vertices: np.ndarray, *, which: str, batch: int = 128) -> np.ndarray:
        """(B, n, 3) mm -> (B, 128) unit embeddings."""
        out = []
        for s in range(0, len(vertices), batch):
            out.append(_embed_images(self.nets[which], render_batch(self.renderer, vertices[s:s + batch])))
        return np.concatenate(out) if out else np.zeros((0, 128), np.float32)

    def same(self, a: np.ndarray, b: np.ndarray, *, which: str) -> np.ndarray:
        """Embeddings a, b (B, d) -> (B,) bool d(a, b) < tau."""
        return np.linalg.norm(a - b, axis=1) < self.thresholds[which]["tau"]


def _render_corpus(corpus, idx: np.ndarray, renderer, *, log) -> np.ndarray:
    r = renderer.resolution
    out = np.empty((len(idx), 3, r, r), np.int8)
    t0 = time.time()
    for s in range(0, len(idx), 256):
        v = np.asarray(corpus.vertices[idx[s:s + 256]])
        out[s:s + len(v)] = np.round(render_batch(renderer, v) * 127.0).astype(np.int8)
        if (s // 256) % 8 == 0:
            log(f"  rendered {s + len(v)}/{len(idx)} ({time.time() - t0:.0f}s)")
    return out


def corpus_renders(corpus, renderer, *, cache: Path, log=print) -> tuple[np.ndarray, np.ndarray]:
    """int8 renders (value = normal * 127) of the train and the val + test samples (in index
    order), cached next to ``cache`` as renders-<corpus>-<R>.npy."""
    tr = np.nonzero(corpus.split == "train")[0]
    va = np.nonzero(corpus.split != "train")[0]
    path = cache.with_name(f"renders-{corpus.key}-{renderer.resolution}.npy")
    if path.is_file():
        allr = np.load(path, mmap_mode="r")
    else:
        log(f"rendering {len(tr)} train + {len(va)} val/test samples at {renderer.resolution}^2")
        allr = _render_corpus(corpus, np.arange(len(corpus.split)), renderer, log=log)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path.with_suffix(".tmp.npy"), allr)
        os.replace(path.with_suffix(".tmp.npy"), path)
    return np.asarray(allr[tr]), np.asarray(allr[va])


@dataclass(frozen=True, kw_only=True)
class EmbeddingSetup:
    """The configs of the two nets (shared renderer resolution)."""

    identity: EmbeddingConfig = EmbeddingConfig()
    # expression: batch-hard collapsed (loss stuck at the margin, all embeddings equal) on the
    # much harder expression task; batch-all + an auxiliary softmax head trains (ours)
    expression: EmbeddingConfig = EmbeddingConfig(steps=2500, mining="all", softmax_weight=1.0)

    def __post_init__(self) -> None:
        if self.identity.resolution != self.expression.resolution:
            raise ValueError("both nets must use the same render resolution")

    @classmethod
    def quick(cls) -> "EmbeddingSetup":
        return cls(identity=EmbeddingConfig(steps=20, val_pairs=300),
                   expression=EmbeddingConfig(steps=20, val_pairs=300, mining="all", softmax_weight=1.0))


def _cache_key(corpus_key: str, config: EmbeddingConfig) -> str:
    return json.dumps({"corpus": corpus_key, "config": asdict(config), "format": FORMAT}, sort_keys=True)


def load_or_train_embeddings(corpus, *, setup: EmbeddingSetup = EmbeddingSetup(), cache: Path = DEFAULT_CACHE,
                             retrain: bool = False, shipped: Path | None = SHIPPED, log=print) -> Embedder:
    """The cached nets for this corpus + configs (without a ``cache`` file: the ``shipped`` ones), or
    train the missing / outdated ones (each is checkpointed into ``cache`` as soon as it is trained).
    ``info["<net>_origin"]`` says where each net came from."""
    res = setup.identity.resolution
    renderer = make_renderer(triangles=corpus.triangles, template=corpus.template,
                             config=RenderConfig(resolution=res, region=corpus.region))
    configs = {"identity": setup.identity, "expression": setup.expression}
    keys = {k: _cache_key(corpus.key, c) for k, c in configs.items()}
    state = {"keys": {}, "nets": {}, "thresholds": {}, "info": {}}
    source = cache if cache.is_file() else (shipped if shipped is not None and shipped.is_file() else None)
    if source is not None and not retrain:
        state = torch.load(source, map_location="cpu", weights_only=source != cache)
        state.setdefault("info", {})
        for k in list(state["nets"]):
            if state.get("keys", {}).get(k) != keys.get(k):
                log(f"embedding nets {source}: {k} net is for another corpus/config: retraining it")
                del state["nets"][k]
            else:
                state["info"][f"{k}_origin"] = f"{'cache' if source == cache else 'shipped'} {source}"
    missing = [k for k in configs if k not in state["nets"]]
    if missing:
        state = _train(corpus, renderer, configs={k: configs[k] for k in missing}, keys=keys, cache=cache,
                       state=state, log=log)
    nets = {}
    for k, sd in state["nets"].items():
        net = EmbeddingNet(width=configs[k].width, embed_dim=configs[k].embed_dim)
        net.load_state_dict(sd)
        net.eval()
        nets[k] = net
    return Embedder(renderer=renderer, nets=nets, thresholds=state["thresholds"], info=state["info"])


def _train(corpus, renderer, *, configs: dict, keys: dict, cache: Path, state: dict, log) -> dict:
    tr = np.nonzero(corpus.split == "train")[0]
    va = np.nonzero(corpus.split != "train")[0]
    t0 = time.time()
    img_tr, img_va = corpus_renders(corpus, renderer, cache=cache, log=log)
    state["info"]["render_s"] = time.time() - t0
    for which, config in configs.items():
        rng = np.random.default_rng(config.seed + 1)
        if which == "identity":
            sel_tr = np.arange(len(tr))
            lab = corpus.identity[tr]
        else:
            sel_tr = np.nonzero(corpus.label[tr] >= 0)[0]
            lab = corpus.label[tr][sel_tr]
        t1 = time.time()
        log(f"training {which} embedding on {len(sel_tr)} renders, {len(np.unique(lab))} labels")
        net, hist = train_embedding(img_tr[sel_tr], lab, config=config, log=log)
        emb = _embed_images(net, img_va)
        if which == "identity":
            thr = validation_threshold(emb, corpus.identity[va], rng=rng, n_pairs=config.val_pairs, max_far=config.max_far)
        else:
            lv = corpus.label[va]
            m = lv >= 0
            thr = validation_threshold(emb[m], lv[m], rng=rng, n_pairs=config.val_pairs, max_far=config.max_far,
                                       other=corpus.identity[va][m])
        log(f"{which}: tau {thr['tau']:.4f} val accuracy {thr['accuracy']:.4f} FAR {thr['far']:.4f}")
        state.setdefault("keys", {})[which] = keys[which]
        state["nets"][which] = net.state_dict()
        state["thresholds"][which] = thr
        state["info"][f"{which}_config"] = asdict(config)
        state["info"][f"{which}_train_s"] = time.time() - t1
        state["info"][f"{which}_train_samples"] = int(len(sel_tr))
        state["info"][f"{which}_labels"] = int(len(np.unique(lab)))
        state["info"][f"{which}_final_loss"] = float(np.mean(hist[-100:]))
        state["info"][f"{which}_origin"] = f"trained {cache}"
        state["info"]["val_samples"] = int(len(va))
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".tmp")
        torch.save(state, tmp)
        os.replace(tmp, cache)
    return state


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="train and cache the decoupling embedding networks")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--retrain", action="store_true")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    from .data import load_eval_corpus
    corpus = load_eval_corpus()
    e = load_or_train_embeddings(corpus, setup=EmbeddingSetup(), retrain=a.retrain, log=lambda s: print(s, flush=True))
    print(json.dumps(e.thresholds, indent=2))


if __name__ == "__main__":
    main()
