"""Nearest-class-mean judge (ours, not in the thesis): a fixed classifier of the generator's label-code
faces by the mean face of each class of the real labelled train data.

Why: the thesis' generator classification loss (eq. 5.9) asks the critic's class heads whether
G(T^f[c], ·) is class c. Those heads are learned on real faces only and can be satisfied by features
that are not the class: at step 7000 the control's identity head calls 61.1% of G(T^id[c], prior codes)
identity c while the ground truth (nearest train identity in the ICT read-out) says 1.9% (chance 0.5%),
and its expression head 98.7% against 38.6% (``reports/gan_label_codes.md``). This judge cannot be
fooled that way: its only parameters are the class means of the real data, it does not learn, and a
face can raise its score for class c only by moving towards that class' mean shape and away from the
others' (Mensink et al. 2013, "Distance-based image classification", for the nearest-class-mean
classifier).

Objective: for a face x (n_v × 3, mm, template vertex order) and the K class centres μ_k (the mean of
the real labelled train faces of class k, mm),

    logit_k(x) = − d²(x, μ_k) / τ,    d²(x, μ) = (1 / n_v) Σ_i |x_i − μ_i|²   (mm², per vertex),

and the generator adds λ_NCM · CE(softmax(logit(G(T^f[c], ·))), c) for the phase's factor f (class
weights none: the classes of a label-code batch are drawn uniformly). Since every logit shares the
term |x|², the classifier is linear in x, logit_k = (2 ⟨x, μ_k⟩ − |μ_k|²) / (n_v τ) + const(x): what
a face does along directions in which the class means agree (e.g. the expression of an identity
batch, whose identity means all average over the same kind of expressions) does not change the
decision. ``τ`` (mm², ``LossConfig.nearest_mean_temperature_mm2``) sets how soon a face counts as
clearly nearest its own class (loss and gradient fade as the margin grows beyond a few τ).

What is classified (``Trainer``): for identity, the face itself, with μ_k the mean train face of
identity k; for expression and viseme, the face's displacement from the face its code would make with
the neutral label code instead (G(·, T^exp[e], ·) − G(·, T^exp[neutral], ·), all other codes equal,
the subtrahend held constant), with μ_k the mean displacement of the real labelled train faces of
class k from their identity's neutral face, or (``nearest_mean_expression_from = "neutralizer"``) the
expression E(x) of ``gan/linear_neutralizer.py`` of both. Raw faces would not do for these two: the
identity differences (two train identities are a median 13.16 mm apart in the ICT read-out,
``reports/gan_label_codes.md``) are larger than the expression differences the judge must see.
``gan.train`` logs the judges on real labelled train faces at set-up (``Trainer.judge_on_real``);
with the default corpus (``python -m mien_training.gan.train --run /tmp/judge --steps 0 --lambda-pair 1
--lambda-nearest-mean 1 --nearest-mean-margin-quantile 0.5``, 2000 / 560 / 1000 faces): identity 99.35%
nearest their own class, median margin (logit_own − best other) 26.6, CE 0.071; expression 100%, 5.67,
0.049; viseme 99.1%, 1.11, 0.40; with ``--nearest-mean-expression-from neutralizer`` expression 100%,
5.69, viseme 98.4%, 1.05.

Bounded margin (``LossConfig.nearest_mean_margin_quantile``): the judge is linear in x, so plain cross
entropy keeps rewarding a face for moving further along μ_c − μ_k, past the class mean: a caricature
scores better than the class' real faces. Measured (fine-tune of the control from step 7000 to 8000,
plain CE; ``reports/gan_nearest_mean_ft_labels.md``, ``gan_nearest_mean_ft.md``): the median expression part
of G(·, T^exp[happiness], ·) grew to 11.12 mm rms where the real happy train faces have 4.99 mm (control
4.24 mm), and the neutral label codes' faces carried 6.93 mm (real neutral faces 0.15 mm, control 3.41). With the quantile q set, the target of the cross entropy is label-smoothed
(ε of :func:`smoothing_for_margin`) so that its minimum lies where the face's margin to every other
class is m_q, the q-quantile of the margins of the real labelled train faces of that factor
(margin of a face of class c: min over k ≠ c of logit_c − logit_k, in units of τ): a generated face
is pushed until it is as clearly its class as the real faces are, and pulled back beyond.

Measured (fine-tunes of the control pair_id_fp32 from step 7000 to 8000, weight 1; ``reports/
gan_nearest_mean_ft_labels.md``, ``_ft_probe.md``, ``gan_nearest_mean_ft8000.md``, ``_neu_ft8000.md``):
the ground truth agrees far more often that a label code makes its class (expression 57.8 / 55.3 /
66.5% with plain CE / bounded margin / neutraliser, control 38.6%; identity 11.9 / 12.4 / 13.2%, control
1.9%; happiness 77.5 / 70.0 / 35.5%, control 3.0%) and Dec-Id rises (94.5 and 96.3 vs 90.2), but plain
CE and the bounded margin make caricatures (expression part of the happiness code 11.1 / 9.8 mm rms,
real 5.0 mm) and the neutraliser variant, which does not, still loses Dec-Exp over chance (43.6 at
chance 31.2 vs 46.2 at 19.6) and specificity (5.57 vs 4.51 mm). Off by default.

Shapes: centres (K, n_v, 3) float32 mm; faces (B, n_v, 3) mm; logits (B, K). Classes without
labelled train faces have no centre: a factor whose label-code classes are not all present is an
error (a centre of zeros would be a class at the origin).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

__all__ = ["class_means", "margins", "smoothing_for_margin", "NearestMeanJudge"]


def class_means(vertices: np.ndarray, labels: np.ndarray, *, index: np.ndarray, classes: int,
                chunk: int = 500) -> np.ndarray:
    """(classes, n_v, 3) float32 mean face (mm) of the samples ``index`` of each label 0..classes−1.

    ``vertices``: (N, n_v, 3) mm (may be a memmap); ``labels``: (N,) int, −1 = unlabelled (ignored),
    labels ≥ ``classes`` (critic-only classes) ignored. Raises ``ValueError`` when a class has no
    labelled sample among ``index``.
    """
    index = np.sort(np.asarray(index, np.int64))
    lab = np.asarray(labels, np.int64)[index]
    keep = (lab >= 0) & (lab < classes)
    index, lab = index[keep], lab[keep]
    counts = np.bincount(lab, minlength=classes)
    if (counts == 0).any():
        missing = np.nonzero(counts == 0)[0].tolist()
        raise ValueError(f"classes {missing[:10]} have no labelled sample: no class mean")
    acc = np.zeros((classes,) + tuple(vertices.shape[1:]), np.float64)
    for s in range(0, index.size, chunk):
        ii = index[s:s + chunk]
        np.add.at(acc, lab[s:s + chunk], np.asarray(vertices[ii], np.float64))
    return (acc / counts[:, None, None]).astype(np.float32)


def margins(logits: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(n,) min over k ≠ label of logit_label − logit_k of (n, K) logits."""
    lg = np.asarray(logits, np.float64)
    n = lg.shape[0]
    own = lg[np.arange(n), labels]
    other = lg.copy()
    other[np.arange(n), labels] = -np.inf
    return own - other.max(1)


def smoothing_for_margin(margin: float, *, classes: int) -> float:
    """Label smoothing ε (PyTorch's: target 1 − ε + ε/K, others ε/K) whose cross entropy is minimal where
    logit_c − logit_k = ``margin`` for every k ≠ c: (1 − ε + ε/K) / (ε/K) = e^margin, so
    ε = K / (e^margin + K − 1). A margin ≤ 0 is refused (the class would not be the face's best)."""
    if not margin > 0:
        raise ValueError(f"the target margin must be > 0, got {margin}")
    return float(classes / (np.exp(min(margin, 700.0)) + classes - 1))


class NearestMeanJudge(nn.Module):
    """logit_k(x) = − d²(x, μ_k) / τ (see the module docstring); no trainable parameters."""

    def __init__(self, *, centres: np.ndarray, temperature_mm2: float) -> None:
        super().__init__()
        c = np.asarray(centres, np.float32)
        if c.ndim != 3 or c.shape[2] != 3 or c.shape[0] < 2:
            raise ValueError(f"centres must be (K >= 2, n_v, 3), got {c.shape}")
        if not np.isfinite(c).all():
            raise ValueError("centres contain NaN or infinite values")
        if not temperature_mm2 > 0:
            raise ValueError(f"temperature_mm2 must be > 0, got {temperature_mm2}")
        self.temperature = float(temperature_mm2)
        # distances are taken relative to the centres' mean (float32 cancellation: faces are ~100 mm
        # from the origin, a few mm from each other)
        origin = c.astype(np.float64).mean(0)
        self.register_buffer("origin", torch.from_numpy(origin.reshape(-1).astype(np.float32)), persistent=False)
        rel = (c.astype(np.float64) - origin[None]).reshape(c.shape[0], -1).astype(np.float32)
        self.register_buffer("centres", torch.from_numpy(rel), persistent=False)
        self.register_buffer("centre_sq", (self.centres.double() ** 2).sum(1).float(), persistent=False)
        self.n_v = c.shape[1]

    def squared_distances(self, x: Tensor) -> Tensor:
        """(B, n_v, 3) mm -> (B, K) d²(x, μ_k) in mm² per vertex."""
        f = x.float().reshape(x.shape[0], -1) - self.origin[None, :]
        d2 = (f * f).sum(1, keepdim=True) - 2.0 * f @ self.centres.T + self.centre_sq[None, :]
        return d2.clamp_min(0.0) / self.n_v

    def forward(self, x: Tensor) -> Tensor:
        """(B, n_v, 3) mm -> (B, K) logits."""
        return -self.squared_distances(x) / self.temperature
