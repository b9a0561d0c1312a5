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

__all__ = ["EmbeddingDecouplingConfig", "embedding_decoupling"]


@dataclass(frozen=True, kw_only=True)
class EmbeddingDecouplingConfig:
    n: int = 100
    m: int = 20
    seed: int = 0


def embedding_decoupling(model: FaceModel, embedder, *, shared: tuple[str, ...], judge: str,
                         config: EmbeddingDecouplingConfig, region: int | None = None) -> dict:
    """Percentage of (anchor, partner) pairs judged "same" by ``embedder``'s ``judge`` net."""
    t0 = time.time()
    g = torch.Generator().manual_seed(config.seed)
    anchors = model.sample_codes(config.n, generator=g)
    partners = sample_with_shared(model, anchors, repeats=config.m, shared=shared, generator=g)
    ea = embedder.embed(decode_numpy(model, anchors), which=judge)
    ep = embedder.embed(decode_numpy(model, partners), which=judge)
    d = np.linalg.norm(np.repeat(ea, config.m, axis=0) - ep, axis=1)
    same = d < embedder.thresholds[judge]["tau"]
    per_anchor = same.reshape(config.n, config.m).mean(1)
    return {"percent_same": float(100.0 * same.mean()), "std_over_anchors": float(100.0 * per_anchor.std()),
            "mean_distance": float(d.mean()), "tau": float(embedder.thresholds[judge]["tau"]), "n": config.n,
            "m": config.m, "pairs": int(len(d)), "shared": list(shared), "judge": judge, "seed": config.seed,
            "seconds": time.time() - t0}
