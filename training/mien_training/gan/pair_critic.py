"""Same-identity pair critic (ours, not in the thesis): an adversary on *pairs* of faces that share an
identity, so that the non-identity codes cannot move identity.

Why: the thesis' critic judges one face at a time. Its identity head (200-class cross entropy)
and the feature loss (eqs. 5.10-5.11) left the expression / viseme codes free to shift the ICT
identity of a generated face by 4.0 mm rms (real same-identity pairs: 0.38 mm, different
identities: 16 mm): the critic's identity features of generated same-code pairs were already as
close as real same-identity pairs, while the independent identity judge called only 28-41% of them
the same person (``reports/gan_critic.md``). A critic that sees both faces of a pair can tell a
real same-identity pair, whose faces differ by an expression / viseme only, from a generated one
whose identity drifts as well. It matches the joint distribution p(x1, x2 | same identity) of the
data, so it also keeps the generated pairs from collapsing to one expression.

* Real pairs: two different train samples of one identity (the first sample uniform over the
  train split, its partner uniform over the other samples of its identity).
* Generated pairs: G(z_id, z_exp1, z_vis1, z_n1), G(z_id, z_exp2, z_vis2, z_n2), z_id shared,
  every code from the prior N(0, I).
* Input: the two normalised geometry images of a pair (``Discriminator.image``, instance noise
  included) concatenated along the channels, (P, 6, n, n); the critic: Conv3x3/s2 + LReLU 0.2
  blocks (``DiscriminatorConfig.pair_channels``), flatten, Linear -> 1 score.
* Loss: WGAN-GP like the main critic (eq. 5.2 and Gulrajani et al. 2017): the pair critic
  minimises E[P(fake)] - E[P(real)] + gp E[(|grad| - 1)^2]; the generator adds
  ``lambda_pair * (-E[P(fake)])`` to eq. 5.8.

Off by default (``LossConfig.lambda_pair = 0``, as the thesis); the shipped ict-gan trains with it
(``lambda_pair`` 1, ``gan/recipe.py``). A same-expression mirror image was measured worse
(``reports/gan_expression_pair.md``) and removed.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

__all__ = ["PairCritic", "pair_input", "same_identity_pairs", "same_label_pairs"]


class PairCritic(nn.Module):
    """(P, 2 c, n, n) pair images (``pair_input``) -> (P, 1) score; see the module docstring."""

    def __init__(self, *, image_size: int, channels: tuple[int, ...], image_channels: int = 3,
                 leaky_slope: float = 0.2) -> None:
        super().__init__()
        side = image_size // 2 ** len(channels)
        if side < 1:
            raise ValueError(f"{len(channels)} stride-2 blocks do not fit a {image_size}-px image")
        ch = (2 * image_channels,) + tuple(channels)
        blocks = [nn.Sequential(nn.Conv2d(a, b, kernel_size=3, stride=2, padding=1), nn.LeakyReLU(leaky_slope))
                  for a, b in zip(ch[:-1], ch[1:])]
        self.net = nn.Sequential(*blocks, nn.Flatten(), nn.Linear(ch[-1] * side * side, 1))

    def forward(self, pair_image: Tensor) -> Tensor:
        return self.net(pair_image)


def pair_input(images: Tensor) -> Tensor:
    """Images (2P, c, n, n) ordered in pairs (2k, 2k+1) -> (P, 2c, n, n)."""
    if images.shape[0] % 2:
        raise ValueError(f"pairs need an even batch, got {images.shape[0]}")
    return torch.cat([images[0::2], images[1::2]], dim=1)


def same_identity_pairs(*, identity: np.ndarray, train_index: np.ndarray, pairs: int,
                        generator: torch.Generator) -> np.ndarray:
    """(2 ``pairs``,) corpus indices ordered in pairs (2k, 2k+1) of two different train samples with
    the same ``identity`` label (identities with a single train sample are never drawn)."""
    return same_label_pairs(label=identity, train_index=train_index, pairs=pairs, generator=generator)


def same_label_pairs(*, label: np.ndarray, train_index: np.ndarray, pairs: int,
                     generator: torch.Generator) -> np.ndarray:
    """(2 ``pairs``,) corpus indices ordered in pairs (2k, 2k+1) of two different train samples with
    the same ``label`` (labels < 0 = unlabelled and labels with a single train sample are never drawn).

    ``label``: (N,) int labels over the corpus; ``train_index``: (M,) the samples to draw from. The
    first sample is uniform over the eligible train samples, its partner uniform over the other
    samples of its label.
    """
    train_index = np.asarray(train_index)
    lab = np.asarray(label)[train_index]
    order = np.argsort(lab, kind="stable")
    sorted_lab = lab[order]
    starts = np.searchsorted(sorted_lab, sorted_lab, side="left")
    counts = np.searchsorted(sorted_lab, sorted_lab, side="right") - starts
    eligible = np.nonzero((counts >= 2) & (sorted_lab >= 0))[0]    # positions in the sorted order
    if eligible.size == 0:
        raise ValueError("no label has two train samples")
    first = eligible[torch.randint(0, eligible.size, (pairs,), generator=generator).numpy()]
    # partner: uniform over the other (count - 1) samples of the same label
    offset = (torch.rand(pairs, generator=generator, dtype=torch.float64).numpy() * (counts[first] - 1)).astype(np.int64)
    offset = np.minimum(offset, counts[first] - 2)
    rank = first - starts[first]
    partner = starts[first] + offset + (offset >= rank)
    out = np.empty(2 * pairs, np.int64)
    out[0::2] = train_index[order[first]]
    out[1::2] = train_index[order[partner]]
    return out
