"""Labelled expressions as FACS-style combinations of the ICT (ARKit-named) blendshapes.

The six prototypical emotions follow the EMFACS prototypes (Ekman & Friesen; Ekman, Friesen
& Hager 2002), each Action Unit (AU) mapped to the ARKit shapes that produce it:

* AU1 inner brow raiser -> browInnerUp_L/R;  AU2 outer brow raiser -> browOuterUp_L/R
* AU4 brow lowerer -> browDown_L/R;  AU5 upper lid raiser -> eyeWide_L/R
* AU6 cheek raiser -> cheekSquint_L/R (+ a little eyeSquint: orbicularis oculi, lower lid)
* AU7 lid tightener -> eyeSquint_L/R;  AU9 nose wrinkler -> noseSneer_L/R
* AU10 upper lip raiser -> mouthUpperUp_L/R;  AU12 lip corner puller -> mouthSmile_L/R
* AU15 lip corner depressor -> mouthFrown_L/R;  AU16 lower lip depressor -> mouthLowerDown_L/R
* AU17 chin raiser -> mouthShrugLower;  AU20 lip stretcher -> mouthStretch_L/R
* AU23 lip tightener / AU24 lip presser -> mouthPress_L/R (+ mouthRollLower/Upper a little)
* AU25 lips part / AU26 jaw drop -> jawOpen;  AU43 eyes closed (droop) -> eyeBlink_L/R

Recipes give the weights at the apex (intensity 4 of BU-3DFE); intensity level k of
``SampleConfig.intensities`` (default 0.25, 0.5, 0.75, 1.0) scales all weights linearly.
That gives the 25 expressions of the complete tensor: neutral + 6 x 4, named
``neutral``, ``anger_1`` ... ``surprise_4``.

Single ARKit units (all 53 ICT shapes; ICT splits ARKit's browInnerUp into _L/_R and has no
tongueOut) are further labelled samples at ``SampleConfig.arkit_intensity``.
``mouthClose`` is a corrective shape in ARKit (it closes the lips *of an open jaw*): alone
it pushes the lips through each other, so its single-unit sample is jawOpen = mouthClose = w.

Unlabelled samples are random sparse mixtures (``random_mixture``): 3-6 active units with
weights U(0.2, 1), never two mutually exclusive units together (``EXCLUSIVE_PAIRS``), and
mouthClose only with at least as much jawOpen.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = [
    "EMOTIONS",
    "EMOTION_RECIPES",
    "EMOTION_AUS",
    "EXCLUSIVE_PAIRS",
    "tensor_expression_names",
    "recipe_weights",
    "tensor_expression_weights",
    "arkit_unit_weights",
    "random_mixture",
    "validate_recipe",
]

EMOTIONS: tuple[str, ...] = ("neutral", "anger", "disgust", "fear", "happiness", "sadness", "surprise")


def _sym(**kw: float) -> dict[str, float]:
    """Expand ``name=w`` into ``name_L``/``name_R`` for bilateral shapes (names ending in '_')."""
    out: dict[str, float] = {}
    for k, v in kw.items():
        if k.endswith("_"):
            out[k + "L"] = v
            out[k + "R"] = v
        else:
            out[k] = v
    return out


# AU combinations (EMFACS prototypes) and their ARKit realisation at the apex.
EMOTION_AUS: dict[str, str] = {
    "anger": "AU4 + AU5 + AU7 + AU23/24 (+AU17): brows lowered and drawn together, upper lid "
             "raised, lids tightened, lips pressed, chin raised",
    "disgust": "AU9 + AU10 + AU15 + AU16 (+AU4, AU6): nose wrinkled, upper lip raised, lip corners "
               "and lower lip depressed, brows lowered, cheeks raised",
    "fear": "AU1 + AU2 + AU4 + AU5 + AU7 + AU20 + AU26: brows raised and drawn together, upper lid "
            "raised, lids tense, lips stretched horizontally, jaw dropped",
    "happiness": "AU6 + AU12 (+AU25): cheeks raised (crow's feet, lower lid up), lip corners pulled "
                 "up, lips slightly parted",
    "sadness": "AU1 + AU4 + AU15 (+AU17, AU43 droop): inner brows raised (oblique brows), lip "
               "corners depressed, chin raised, lids slightly drooping",
    "surprise": "AU1 + AU2 + AU5B + AU26: whole brow raised, eyes widened, jaw dropped",
}

EMOTION_RECIPES: dict[str, dict[str, float]] = {
    "anger": _sym(browDown_=1.0, eyeWide_=0.3, eyeSquint_=0.6, mouthPress_=0.7, mouthRollLower=0.15,
                  mouthShrugLower=0.35, noseSneer_=0.15),
    "disgust": _sym(noseSneer_=1.0, mouthUpperUp_=0.7, mouthFrown_=0.5, mouthLowerDown_=0.35, browDown_=0.4,
                    cheekSquint_=0.4, eyeSquint_=0.2),
    "fear": _sym(browInnerUp_=0.9, browOuterUp_=0.5, browDown_=0.3, eyeWide_=0.9, eyeSquint_=0.15,
                 mouthStretch_=0.8, jawOpen=0.3),
    "happiness": _sym(cheekSquint_=0.7, eyeSquint_=0.35, mouthSmile_=1.0, mouthUpperUp_=0.15, jawOpen=0.08),
    "sadness": _sym(browInnerUp_=0.85, browDown_=0.25, mouthFrown_=0.8, mouthShrugLower=0.45, eyeBlink_=0.15,
                    mouthPress_=0.15),
    "surprise": _sym(browInnerUp_=1.0, browOuterUp_=1.0, eyeWide_=0.8, jawOpen=0.45, mouthFunnel=0.1),
}

# units that cannot act together (antagonists / opposite directions of one control)
EXCLUSIVE_PAIRS: tuple[tuple[str, str], ...] = (
    ("jawLeft", "jawRight"), ("mouthLeft", "mouthRight"),
    ("eyeLookIn_L", "eyeLookOut_L"), ("eyeLookIn_R", "eyeLookOut_R"),
    ("eyeLookUp_L", "eyeLookDown_L"), ("eyeLookUp_R", "eyeLookDown_R"),
    ("eyeBlink_L", "eyeWide_L"), ("eyeBlink_R", "eyeWide_R"),
    ("mouthPucker", "mouthStretch_L"), ("mouthPucker", "mouthStretch_R"),
)


def validate_recipe(recipe: Mapping[str, float], names: Sequence[str]) -> None:
    unknown = [k for k in recipe if k not in names]
    if unknown:
        raise KeyError(f"recipe uses shapes not in the ICT expression list: {unknown}")


def recipe_weights(recipe: Mapping[str, float], names: Sequence[str], *, scale: float = 1.0) -> np.ndarray:
    """(len(names),) weights of a {shape: weight} recipe, scaled."""
    validate_recipe(recipe, names)
    w = np.zeros(len(names))
    for k, v in recipe.items():
        w[list(names).index(k)] = v * scale
    return w


def tensor_expression_names(*, intensities: Sequence[float]) -> tuple[str, ...]:
    out = ["neutral"]
    for emo in EMOTIONS[1:]:
        out += [f"{emo}_{k + 1}" for k in range(len(intensities))]
    return tuple(out)


def tensor_expression_weights(names: Sequence[str], *, intensities: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weights (25, 53), emotion index (25,) into EMOTIONS and intensity level (25,) (0 = neutral)."""
    rows = [np.zeros(len(names))]
    emo = [0]
    lvl = [0]
    for e, name in enumerate(EMOTIONS[1:], start=1):
        for k, s in enumerate(intensities):
            rows.append(recipe_weights(EMOTION_RECIPES[name], names, scale=s))
            emo.append(e)
            lvl.append(k + 1)
    return np.stack(rows), np.array(emo), np.array(lvl)


def arkit_unit_weights(names: Sequence[str], *, intensity: float) -> np.ndarray:
    """(53, 53): row j activates unit j at ``intensity`` (mouthClose also activates jawOpen)."""
    w = np.eye(len(names)) * intensity
    if "mouthClose" in names and "jawOpen" in names:
        w[list(names).index("mouthClose"), list(names).index("jawOpen")] = intensity
    return w


def random_mixture(names: Sequence[str], *, rng: np.random.Generator, n_units: tuple[int, int],
                   weight: tuple[float, float]) -> np.ndarray:
    """Random sparse combination of units (see module docstring)."""
    names = list(names)
    excl = {n: set() for n in names}
    for a, b in EXCLUSIVE_PAIRS:
        if a in excl and b in excl:
            excl[a].add(b)
            excl[b].add(a)
    k = int(rng.integers(n_units[0], n_units[1] + 1))
    order = rng.permutation(len(names))
    chosen: list[int] = []
    for j in order:
        if len(chosen) == k:
            break
        if any(names[c] in excl[names[j]] for c in chosen):
            continue
        chosen.append(int(j))
    w = np.zeros(len(names))
    w[chosen] = rng.uniform(weight[0], weight[1], size=len(chosen))
    if "mouthClose" in names and "jawOpen" in names:
        ic, io = names.index("mouthClose"), names.index("jawOpen")
        if w[ic] > 0:
            w[io] = max(w[io], w[ic])
    return w
