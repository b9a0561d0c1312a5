"""Trajectories of scan sequences: ARKit weights (expression, speech, blinks) and head motion per frame.

All trajectories are functions of time sampled at ``fps`` (frames per second), seeded by ``rng``:

* ``expression_trajectory``: emotion keyframes (the corpus' EMFACS recipes, ``corpus.expressions``) at
  random intensities every 0.5-1.2 s, eased between keyframes (smoothstep), starting from neutral;
* ``speech_trajectory``: a random viseme string (``corpus.visemes``) at 8-13 visemes/s with pauses,
  piecewise-constant targets smoothed by a Gaussian (sigma 35 ms: coarticulation), amplitude jitter;
* ``blink_trajectory``: eyeBlink pulses (150-250 ms) every 2-4 s;
* ``head_motion``: yaw/pitch/roll in degrees and a translation in mm as sums of 2-3 sinusoids per axis
  (0.1-0.8 Hz), smooth at any frame rate, within ``max_deg`` of a base pose.

Weights are (F, 53) in the order of ``names`` (the ICT / ARKit unit names), clipped to [0, 1].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..corpus.expressions import EMOTION_RECIPES, recipe_weights
from ..corpus.visemes import VISEME_NAMES, VISEME_RECIPES

__all__ = ["HeadMotion", "expression_trajectory", "speech_trajectory", "blink_trajectory", "head_motion",
           "sequence_weights", "TRAJECTORY_KINDS"]

TRAJECTORY_KINDS = ("emotion", "speech", "speech_emotion")


@dataclass(frozen=True)
class HeadMotion:
    """Per frame: ``angles_deg`` (F, 3) yaw (about y), pitch (about x), roll (about z) in the model frame;
    ``translation_mm`` (F, 3)."""

    angles_deg: np.ndarray
    translation_mm: np.ndarray


def _ease(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def expression_trajectory(n_frames: int, fps: float, *, names: Sequence[str], rng: np.random.Generator,
                          intensity: tuple[float, float] = (0.3, 1.0)) -> np.ndarray:
    """(F, 53) emotion keyframes eased into each other (see module docstring)."""
    t = np.arange(n_frames) / fps
    key_t = [0.0]
    key_w = [np.zeros(len(names))]
    emotions = list(EMOTION_RECIPES)
    while key_t[-1] < t[-1] + 1e-9 if n_frames else False:
        key_t.append(key_t[-1] + rng.uniform(0.5, 1.2))
        if rng.random() < 0.2:
            key_w.append(np.zeros(len(names)))
        else:
            e = emotions[int(rng.integers(len(emotions)))]
            key_w.append(recipe_weights(EMOTION_RECIPES[e], names, scale=float(rng.uniform(*intensity))))
    key_t = np.asarray(key_t)
    key_w = np.asarray(key_w)
    seg = np.clip(np.searchsorted(key_t, t, side="right") - 1, 0, len(key_t) - 2)
    s = _ease((t - key_t[seg]) / (key_t[seg + 1] - key_t[seg]))[:, None]
    return np.clip((1 - s) * key_w[seg] + s * key_w[seg + 1], 0.0, 1.0)


def speech_trajectory(n_frames: int, fps: float, *, names: Sequence[str], rng: np.random.Generator,
                      rate_hz: tuple[float, float] = (8.0, 13.0), coarticulation_s: float = 0.035) -> np.ndarray:
    """(F, 53) visemes of random 'words' with pauses, smoothed (see module docstring)."""
    dt = 1.0 / 1000.0                       # build at 1 kHz, then sample the frames
    dur = n_frames / fps + 0.5
    m = int(np.ceil(dur / dt))
    target = np.zeros((m, len(names)))
    pos = 0.0
    rate = rng.uniform(*rate_hz)
    while pos < dur:
        if rng.random() < 0.12:            # a pause (silence, the neutral mouth)
            pos += rng.uniform(0.1, 0.35)
            continue
        v = VISEME_NAMES[int(rng.integers(len(VISEME_NAMES)))]
        length = rng.uniform(0.6, 1.4) / rate
        a, b = int(pos / dt), min(m, int((pos + length) / dt))
        target[a:b] = recipe_weights(VISEME_RECIPES[v], names, scale=float(rng.uniform(0.7, 1.2)))
        pos += length
    sig = coarticulation_s / dt
    k = np.arange(-int(4 * sig), int(4 * sig) + 1)
    ker = np.exp(-0.5 * (k / sig) ** 2)
    ker /= ker.sum()
    pad = np.pad(target, ((len(k) // 2, len(k) // 2), (0, 0)), mode="edge")
    smooth = np.stack([np.convolve(pad[:, j], ker, mode="valid") for j in range(len(names))], axis=1)
    frames = np.clip((np.arange(n_frames) / fps / dt).astype(np.int64), 0, m - 1)
    return np.clip(smooth[frames], 0.0, 1.0)


def blink_trajectory(n_frames: int, fps: float, *, names: Sequence[str], rng: np.random.Generator) -> np.ndarray:
    """(F, 53) eyeBlink_L/R pulses (raised-cosine, 150-250 ms) every 2-4 s, the first within 0.3-1.5 s."""
    t = np.arange(n_frames) / fps
    out = np.zeros((n_frames, len(names)))
    bl = [names.index(n) for n in ("eyeBlink_L", "eyeBlink_R") if n in names]
    start = rng.uniform(0.3, 1.5)
    while start < t[-1] + 1 if n_frames else False:
        d = rng.uniform(0.15, 0.25)
        x = (t - start) / d
        pulse = np.where((x >= 0) & (x <= 1), 0.5 - 0.5 * np.cos(2 * np.pi * x), 0.0) * rng.uniform(0.8, 1.0)
        out[:, bl] = np.maximum(out[:, bl], pulse[:, None])
        start += rng.uniform(2.0, 4.0)
    return out


def head_motion(n_frames: int, fps: float, *, rng: np.random.Generator, base_deg=(0.0, 0.0, 0.0),
                max_deg: float = 30.0, amplitude_deg=(12.0, 8.0, 5.0), translation_mm: float = 10.0) -> HeadMotion:
    """Smooth head motion around ``base_deg`` (yaw, pitch, roll), each angle kept within +-``max_deg``."""
    t = np.arange(n_frames) / fps
    ang = np.zeros((n_frames, 3))
    tr = np.zeros((n_frames, 3))
    for k in range(3):
        for _ in range(int(rng.integers(2, 4))):
            f, ph = rng.uniform(0.1, 0.8), rng.uniform(0, 2 * np.pi)
            ang[:, k] += amplitude_deg[k] * rng.uniform(0.3, 0.7) * np.sin(2 * np.pi * f * t + ph)
            f, ph = rng.uniform(0.1, 0.6), rng.uniform(0, 2 * np.pi)
            tr[:, k] += translation_mm * rng.uniform(0.2, 0.5) * np.sin(2 * np.pi * f * t + ph)
    ang = np.asarray(base_deg, np.float64)[None] + ang
    ang = max_deg * np.tanh(ang / max_deg)            # soft limit, still smooth
    return HeadMotion(angles_deg=ang, translation_mm=tr)


def sequence_weights(kind: str, n_frames: int, fps: float, *, names: Sequence[str],
                     rng: np.random.Generator) -> np.ndarray:
    """(F, 53) weights of a sequence of ``kind`` (``TRAJECTORY_KINDS``), blinks included."""
    if kind == "emotion":
        w = expression_trajectory(n_frames, fps, names=names, rng=rng)
    elif kind == "speech":
        w = speech_trajectory(n_frames, fps, names=names, rng=rng)
    elif kind == "speech_emotion":
        w = speech_trajectory(n_frames, fps, names=names, rng=rng) + \
            0.5 * expression_trajectory(n_frames, fps, names=names, rng=rng, intensity=(0.3, 0.7))
    else:
        raise ValueError(f"unknown trajectory kind {kind!r}: one of {TRAJECTORY_KINDS}")
    return np.clip(np.maximum(w, blink_trajectory(n_frames, fps, names=names, rng=rng)), 0.0, 1.0)
