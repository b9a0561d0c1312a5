"""Losses of the multilinear autoencoder (thesis eq. 3.5-3.10).

Generative loss (``generative_loss``), eq. 3.5: squared vertex L2 between reconstruction and target.

Latent loss (``LatentBank``, ``latent_loss``), eq. 3.7-3.9.

For a mode j (identity or expression) and a labelled code w_i in the batch, eq. 3.7 averages
||w_i - w_p||^2 over all training codes w_p that share its label. The average over the
*whole training set* is needed, so we keep a bank with the latest code of every training
sample (refreshed with each batch's codes, detached). Writing mu_g and V_g for the mean and
the total variance of group g in the bank,

    (1/|W_g|) sum_p ||w_i - w_p||^2 = ||w_i - mu_g||^2 + V_g .

V_g does not depend on w_i through the batch, so it enters the value but not the gradient.
The global gradient of eq. 3.9 is 4 (w_i - mu_g) (the factor 4 counts the symmetric term
where w_i appears in the other codes' sums); we reproduce it exactly by using
2 ||w_i - mu_g||^2 for the gradient-carrying part.
"""

from __future__ import annotations

import torch

__all__ = ["generative_loss", "LatentBank", "latent_loss"]


def generative_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of the per-vertex squared Euclidean error, averaged over vertices.

    pred, target: (B, n, 3) in mm. Eq. 3.5 sums ||x_i - x_hat_i||^2 over all 3n coordinates;
    we divide by n (a constant factor) so that the value reads as a mean squared vertex
    distance in mm^2.
    """
    return ((pred.float() - target.float()) ** 2).sum(-1).mean()


class LatentBank:
    """Latest code of each training sample, per mode, with per-label group means."""

    def __init__(self, *, labels: dict[str, torch.Tensor], dims: dict[str, int]) -> None:
        # labels[mode]: (N,) int64, -1 = unlabelled
        self.labels = {m: l.long() for m, l in labels.items()}
        n = next(iter(labels.values())).numel()
        self.codes = {m: torch.zeros(n, dims[m]) for m in labels}
        self.n_groups = {m: int(l.max().item()) + 1 if (l >= 0).any() else 0 for m, l in self.labels.items()}

    @torch.no_grad()
    def update(self, mode: str, index: torch.Tensor, codes: torch.Tensor) -> None:
        self.codes[mode][index] = codes.detach().float().cpu()

    @torch.no_grad()
    def group_stats(self, mode: str) -> tuple[torch.Tensor, torch.Tensor]:
        """(n_groups, d) group means and (n_groups,) total variances over labelled samples."""
        lab = self.labels[mode]
        g = self.n_groups[mode]
        c = self.codes[mode]
        d = c.shape[1]
        mask = lab >= 0
        cnt = torch.zeros(g).index_add_(0, lab[mask], torch.ones(int(mask.sum())))
        s = torch.zeros(g, d).index_add_(0, lab[mask], c[mask])
        s2 = torch.zeros(g).index_add_(0, lab[mask], (c[mask] ** 2).sum(1))
        cnt = cnt.clamp(min=1)
        mu = s / cnt[:, None]
        var = (s2 / cnt - (mu**2).sum(1)).clamp(min=0)
        return mu, var


def latent_loss(codes: dict[str, torch.Tensor], labels: dict[str, torch.Tensor], bank: LatentBank | None = None,
                *, group_stats: dict[str, tuple[torch.Tensor, torch.Tensor]] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """L_L = sum_j L_L^(j) (eq. 3.8).

    codes[mode]: (B, d) batch codes; labels[mode]: (B,) labels (-1 = unlabelled).
    Group statistics come from ``bank`` (full training set, eq. 3.7) or, if given,
    ``group_stats``; without either, the batch itself is used as the "training set".
    Returns (loss_for_backward, value_of_eq_3_8).
    """
    total = None
    value = None
    for mode, w in codes.items():
        lab = labels[mode].long().to(w.device)
        mask = lab >= 0
        if not bool(mask.any()):
            continue
        wl = w[mask].float()
        ll = lab[mask]
        if group_stats is not None:
            mu, var = group_stats[mode]
        elif bank is not None:
            mu, var = bank.group_stats(mode)
        else:
            g = int(ll.max()) + 1
            cnt = torch.zeros(g, device=w.device).index_add_(0, ll, torch.ones_like(ll, dtype=torch.float32))
            mu = torch.zeros(g, w.shape[1], device=w.device).index_add_(0, ll, wl.detach()) / cnt.clamp(min=1)[:, None]
            s2 = torch.zeros(g, device=w.device).index_add_(0, ll, (wl.detach() ** 2).sum(1))
            var = (s2 / cnt.clamp(min=1) - (mu**2).sum(1)).clamp(min=0)
        mu = mu.to(wl)
        var = var.to(wl)
        dev = ((wl - mu[ll]) ** 2).sum(1)  # (m,)
        term = 2.0 * dev.mean()
        val = (dev + var[ll]).mean().detach()
        total = term if total is None else total + term
        value = val if value is None else value + val
    if total is None:
        z = next(iter(codes.values())).sum() * 0.0
        return z, z.detach()
    return total, value
