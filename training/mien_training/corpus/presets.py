"""Presets and the expression prior of a bundle whose expression code is the 53 ARKit weights.

Objective: presets with an exact meaning (no fitting). The expression code of ``ict-mae`` and
``ict-linear`` is the vector of ICT/ARKit unit weights, so
* an ARKit preset is that unit at weight 1 (``corpus.expressions.arkit_unit_weights``; the
  corrective mouthClose comes with jawOpen at 1, as ARKit defines it on an open jaw);
* an emotion preset is the corpus' apex of that emotion (its EMFACS recipe at intensity 1);
* a viseme preset is its recipe (``corpus.visemes``); ``neutral`` is the zero code.
The editor's preset rule ``mean + t (code - mean)`` with the prior mean at the neutral (0)
scales the displacement linearly from the neutral for these models.

Expression prior: mean 0 (the neutral), std_j = (largest training weight of unit j) / 3, so
that a slider's +-3 sigma spans the training data's range of that unit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .expressions import EMOTION_RECIPES, EMOTIONS, arkit_unit_weights, recipe_weights
from .visemes import VISEME_NAMES, VISEME_RECIPES

__all__ = ["arkit_presets", "expression_prior", "SIGMA_SPAN"]

SIGMA_SPAN = 3.0


def arkit_presets(names: Sequence[str], *, partial: bool = False) -> list[dict]:
    """[{name, group, factor, code (53,), description}] for neutral, emotions, visemes, units.
    ``partial``: for a subset of the unit names, leave out the recipes that need other units."""
    names = list(names)
    out = []

    def usable(recipe) -> bool:
        return not partial or all(k in names for k in recipe)

    for e in EMOTIONS:
        if e != "neutral" and not usable(EMOTION_RECIPES[e]):
            continue
        w = np.zeros(len(names)) if e == "neutral" else recipe_weights(EMOTION_RECIPES[e], names)
        desc = "neutral expression" if e == "neutral" else f"{e} at full intensity (the corpus' EMFACS recipe at its apex)"
        out.append({"name": e, "group": "emotion", "factor": "expression", "code": w, "description": desc})
    for v in VISEME_NAMES:
        if v == "sil" or not usable(VISEME_RECIPES[v]):
            continue
        out.append({"name": f"viseme_{v}", "group": "viseme", "factor": "expression",
                    "code": recipe_weights(VISEME_RECIPES[v], names), "description": f"viseme {v} (corpus recipe)"})
    aw = arkit_unit_weights(names, intensity=1.0)
    for j, nm in enumerate(names):
        extra = " (with jawOpen at 1: a corrective of the open jaw)" if nm == "mouthClose" else ""
        out.append({"name": nm, "group": "arkit", "factor": "expression", "code": aw[j],
                    "description": f"ARKit unit {nm} at weight 1{extra}"})
    return out


def expression_prior(training_weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean (53,) zeros, std (53,)) from the training samples' ARKit weights (N, 53)."""
    w = np.abs(np.asarray(training_weights, np.float64))
    top = w.max(axis=0)
    if np.any(top <= 0):
        raise ValueError("a unit never appears in the training weights")
    return np.zeros(w.shape[1]), top / SIGMA_SPAN
