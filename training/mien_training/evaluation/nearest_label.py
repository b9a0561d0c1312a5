"""Which known class a face is, by ground truth: nearest class centre in one part of the ICT read-out.

Objective: given faces read out with the least-squares ICT model (``decoupling_ground_truth.IctReadout``:
x − μ = A w_id + B w_exp + r) and known classes with ground-truth weights of one part (the corpus' train
identities with their ICT identity weights, or the GAN's expression classes with the mean ICT expression
weights of their labelled faces), give every face the class c minimising the distance between that
part of the face and the class centre,

    d(w, w_c) = rms over the V read-out vertices of |P (w − w_c)|   (mm per vertex),

with P = A (identity) or B (expression), i.e. sqrt((w − w_c)ᵀ M (w − w_c)) with M = P Pᵀ / V, so that a
mode counts by how far it moves the face (raw identity weights are in prior-std units and every one
counts the same, whether it moves the chin or an ear). No learned judge is involved: this is the
question a GAN critic's class head answers for a generated face, asked of the face's ICT weights.

Shapes: read-out weights of the part (n, d), class centres (k, d); distances (n, k) in mm; labels
index the classes (0..k−1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["part_metric", "part_distances", "NearestLabel", "nearest_label"]


def part_metric(modes: np.ndarray, *, rows: slice, vertex_count: int) -> np.ndarray:
    """(d, d) M = P Pᵀ / V of the read-out's ``modes`` ((d_id + d_exp, 3V), identity rows first) ``rows``."""
    p = np.asarray(modes[rows], np.float64)
    if p.shape[1] != 3 * vertex_count:
        raise ValueError(f"modes have {p.shape[1]} columns, expected 3 × {vertex_count}")
    return p @ p.T / vertex_count


def part_distances(w: np.ndarray, centres: np.ndarray, *, metric: np.ndarray) -> np.ndarray:
    """(n, k) d(w_i, w_c) in mm per vertex (see the module docstring)."""
    w = np.asarray(w, np.float64)
    c = np.asarray(centres, np.float64)
    wm, cm = w @ metric, c @ metric
    d2 = (wm * w).sum(1)[:, None] - 2.0 * wm @ c.T + (cm * c).sum(1)[None, :]
    return np.sqrt(np.maximum(d2, 0.0))


@dataclass(frozen=True, kw_only=True)
class NearestLabel:
    label: np.ndarray            # (n,) index of the nearest class
    distance_mm: np.ndarray      # (n,) distance to it
    own_mm: np.ndarray | None    # (n,) distance to the face's own class (when targets are given)
    other_mm: np.ndarray | None  # (n,) distance to the nearest class other than its own


def nearest_label(w: np.ndarray, centres: np.ndarray, *, metric: np.ndarray,
                  targets: np.ndarray | None = None) -> NearestLabel:
    """Nearest class of each face; with ``targets`` ((n,) the class each face is meant to be) also its
    distance to that class and to the nearest other one."""
    d = part_distances(w, centres, metric=metric)
    lab = d.argmin(1)
    own = other = None
    if targets is not None:
        t = np.asarray(targets, np.int64)
        rows = np.arange(len(t))
        own = d[rows, t]
        masked = d.copy()
        masked[rows, t] = np.inf
        other = masked.min(1)
    return NearestLabel(label=lab, distance_mm=d[np.arange(len(d)), lab], own_mm=own, other_mm=other)
