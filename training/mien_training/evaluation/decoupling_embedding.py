"""Decoupling by embeddings (thesis §5.4.3, protocol of Donahue et al. 2018).

Objective: how often a face and a partner that shares only one factor's code are judged
to show the same identity (resp. expression) by the embedding networks of
``evaluation.embedding``. For each of n random faces x_i = G(z_i) we draw m partners whose
``shared`` factors are copied from z_i and all other factors (including the GAN's noise)
resampled from the prior, and report the percentage of the n * m pairs with embedding
distance below the validation threshold tau (higher is better).

"identity": shared = the model's identity factors, judged by the identity net;
"expression": shared = its expression factors (for the GAN: expression *and* viseme codes),
judged by the expression net. For the GAN, ``factor_sets`` can add partial variants, e.g.
shared = ("viseme",) only, also judged by the expression net.

Shapes/units: percentages; distances dimensionless. Thesis: n = m = 100; see the report
for the sizes used here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from .face_models import FaceModel, decode_numpy, sample_with_shared

__all__ = ["EmbeddingDecouplingConfig", "DecouplingPairs", "decoupling_pairs", "embedding_decoupling", "embedding_chance"]


@dataclass(frozen=True, kw_only=True)
class EmbeddingDecouplingConfig:
    n: int = 100
    m: int = 20
    seed: int = 0


@dataclass(frozen=True)
class DecouplingPairs:
    """The (anchor, partner) pairs of one decoupling test, anchor-major (partner k of anchor i is row i * m + k)."""

    anchors: np.ndarray       # (n, V, 3) mm
    partners: np.ndarray      # (n * m, V, 3) mm
    distance: np.ndarray      # (n * m,) embedding distance of each partner to its anchor
    same: np.ndarray          # (n * m,) bool: distance < tau


def decoupling_pairs(model: FaceModel, embedder, *, shared: tuple[str, ...], judge: str,
                     config: EmbeddingDecouplingConfig) -> DecouplingPairs:
    """Draw the test's pairs (``config.seed``: the same pairs on every call) and judge them."""
    g = torch.Generator().manual_seed(config.seed)
    anchors = model.sample_codes(config.n, generator=g)
    partners = sample_with_shared(model, anchors, repeats=config.m, shared=shared, generator=g)
    va, vp = decode_numpy(model, anchors), decode_numpy(model, partners)
    ea = embedder.embed(va, which=judge)
    ep = embedder.embed(vp, which=judge)
    d = np.linalg.norm(np.repeat(ea, config.m, axis=0) - ep, axis=1)
    return DecouplingPairs(anchors=va, partners=vp, distance=d, same=d < embedder.thresholds[judge]["tau"])


def embedding_decoupling(model: FaceModel, embedder, *, shared: tuple[str, ...], judge: str,
                         config: EmbeddingDecouplingConfig, region: int | None = None) -> dict:
    """Percentage of (anchor, partner) pairs judged "same" by ``embedder``'s ``judge`` net."""
    t0 = time.time()
    pairs = decoupling_pairs(model, embedder, shared=shared, judge=judge, config=config)
    d, same = pairs.distance, pairs.same
    per_anchor = same.reshape(config.n, config.m).mean(1)
    return {"percent_same": float(100.0 * same.mean()), "std_over_anchors": float(100.0 * per_anchor.std()),
            "mean_distance": float(d.mean()), "tau": float(embedder.thresholds[judge]["tau"]), "n": config.n,
            "m": config.m, "pairs": int(len(d)), "shared": list(shared), "judge": judge, "seed": config.seed,
            "seconds": time.time() - t0}


def embedding_chance(model: FaceModel, embedder, *, config: EmbeddingDecouplingConfig, judges=("identity", "expression")) -> dict:
    """The same statistic for *unrelated* pairs (no factor shared, both faces drawn from the
    prior): the rate at which each judge calls two random faces of this model "same". A
    decoupling score is only informative above this chance level (a model with little
    diversity scores high on both; thesis §5.4.3: "a good decoupling value can be obtained
    when the diversity is poor")."""
    t0 = time.time()
    g = torch.Generator().manual_seed(config.seed + 7)
    anchors = model.sample_codes(config.n, generator=g)
    partners = sample_with_shared(model, anchors, repeats=config.m, shared=(), generator=g)
    va, vp = decode_numpy(model, anchors), decode_numpy(model, partners)
    from .render import render_batch
    ia = np.concatenate([render_batch(embedder.renderer, va[s:s + 128]) for s in range(0, len(va), 128)])
    out = {"n": config.n, "m": config.m, "pairs": config.n * config.m}
    ip = [render_batch(embedder.renderer, vp[s:s + 128]) for s in range(0, len(vp), 128)]
    ip = np.concatenate(ip)
    from .embedding import _embed_images
    for j in judges:
        ea, ep = _embed_images(embedder.nets[j], ia), _embed_images(embedder.nets[j], ip)
        d = np.linalg.norm(np.repeat(ea, config.m, axis=0) - ep, axis=1)
        out[j] = {"percent_same": float(100.0 * (d < embedder.thresholds[j]["tau"]).mean()), "mean_distance": float(d.mean())}
    out["seconds"] = time.time() - t0
    return out
