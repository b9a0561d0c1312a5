"""Neutral anchor critic (ours, not in the thesis): an adversary on the generator's *neutral* faces
alone, so that the identity code cannot give "neutral" an expression of its own.

Why: the shipped GAN's identity code moves 67.9 % of its faces' expression geometry, and its
``neutral`` + ``viseme_sil`` presets carry an ICT expression part of 3.63 mm rms on random identities
where the corpus' neutral faces have 0.15 mm (``reports/gan_leakage.md``). The thesis' critic judges
every face against the whole data distribution, where an expression offset is realistic; its
expression head sees 7 emotions on 8 % of the samples, and its identity head is happy with any
expression. Nothing compares the faces generated *at the neutral label codes* with the neutral faces
of the data. This critic does: it matches the distribution of G(z_id, T^exp[neutral], T^vis[sil],
z_noise) over the identity and noise priors to the distribution of the labelled neutral train faces,
so the neutral faces may vary only as the data's neutral faces vary, i.e. by identity.

* Real faces: the train samples labelled neutral (expression class ``neutral`` or viseme class
  ``sil``, ``gan/labels.py``; in this corpus both label the 200 neutral train faces, one per identity,
  and no other face). Labels the GAN's classifier already uses: no extra supervision.
* Generated faces: G(z_id, T^exp[neutral], T^vis[sil], z_noise), z_id and z_noise from the prior
  N(0, I), the fixed label codes T of the run (the codes the bundle ships as the ``neutral`` and
  ``viseme_sil`` presets).
* Input: one normalised geometry image (``Discriminator.image``, instance noise included),
  (P, 3, n, n); the critic: ``PairCritic`` with ``images=1`` (the same Conv3x3/s2 + LReLU 0.2 blocks,
  ``DiscriminatorConfig.pair_channels``), its own weights.
* Loss: WGAN-GP (eq. 5.2, Gulrajani et al. 2017): the critic minimises E[N(fake)] - E[N(real)] +
  gp E[(|grad| - 1)^2] on ``LossConfig.neutral_count`` faces of each per critic step; the generator
  adds ``lambda_neutral * (-E[N(fake)])`` to eq. 5.8.

Off by default (``LossConfig.lambda_neutral = 0``); a run without it draws exactly the random numbers
it drew before this critic existed.

Measured (``reports/gan_neutral_critic.md``, ``reports/gan_neutral_probe.md``; pair_id's settings in
fp32 with and without ``lambda_neutral`` 1, 900 steps): it does not do what it is for. From step 450 on
the identity code moves *more* of the expression part (step 900: 95.8 % vs 89.3 %), the faces at the
neutral label codes carry a larger expression part (4.07 vs 3.62 mm rms; corpus neutral faces
0.15 mm), and Dec-Exp above chance falls (-0.7 vs 3.4 points); only the identity side gains (GT
identity ratio 0.19 vs 0.27).
"""

from __future__ import annotations

import numpy as np
import torch

from .labels import GanLabels

__all__ = ["NEUTRAL_CODES", "neutral_train_index", "neutral_codes"]

#: the fixed label code of each labelled factor that a neutral face carries
NEUTRAL_CODES: dict[str, str] = {"expression": "neutral", "viseme": "sil"}


def neutral_train_index(labels: GanLabels) -> np.ndarray:
    """(M,) sorted corpus indices of the train samples labelled neutral (expression ``neutral`` or
    viseme ``sil``). Raises ``ValueError`` where there is none."""
    tr = np.asarray(labels.train_index)
    neutral = np.zeros(tr.shape[0], bool)
    for f, name in NEUTRAL_CODES.items():
        names = labels.names.get(f, ())
        if name in names:
            neutral |= labels.of(f)[tr] == names.index(name)
    idx = np.sort(tr[neutral])
    if idx.size == 0:
        raise ValueError("no train sample is labelled neutral (expression 'neutral' or viseme 'sil')")
    return idx


def neutral_codes(*, fixed_codes: dict[str, torch.Tensor], factor_dims: dict[str, int], label_names: dict,
                  count: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
    """Codes of ``count`` generated neutral faces: T^exp[neutral], T^vis[sil] (every factor of
    ``NEUTRAL_CODES`` the model has), every other code from the prior N(0, I)."""
    codes = {f: torch.randn(count, d, generator=generator) for f, d in factor_dims.items()}
    for f, name in NEUTRAL_CODES.items():
        if f in codes and f in fixed_codes:
            c = tuple(label_names[f]).index(name)
            codes[f] = fixed_codes[f][c].expand(count, -1).clone()
    return codes

