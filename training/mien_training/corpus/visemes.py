"""Visemes: the Oculus/Meta OVR LipSync set (derived from MPEG-4 FBA visemes), as recipes
of ICT (ARKit-named) blendshapes.

The full set is 15: sil, PP, FF, TH, DD, kk, CH, SS, nn, RR, aa, E, ih, oh, ou. ``sil``
(silence) is the rest pose, identical to the ``neutral`` expression, so it is not a
separate labelled sample: the corpus uses the other 14 (``VISEME_NAMES``), labelled
``viseme:<name>``. The tongue is not in the face area, so visemes that differ mainly by
the tongue (TH, DD, nn, kk) differ here by jaw opening and lip shape only.

| viseme | phonemes | articulation | recipe rationale |
|---|---|---|---|
| PP | p, b, m | lips closed and pressed | mouthPress + lips rolled in; a little jawOpen with mouthClose keeps them sealed |
| FF | f, v | lower lip under the upper teeth | mouthRollLower, upper lip raised a little |
| TH | th | tongue between the teeth, small opening | small jawOpen, lips slightly apart |
| DD | t, d | tongue on alveolar ridge, small opening | jawOpen 0.2, lips slightly stretched |
| kk | k, g | back of tongue, medium opening | jawOpen 0.25, lips stretched |
| CH | tS, dZ, S | lips protruded and rounded, teeth near | mouthFunnel + pucker, upper/lower lip off the teeth |
| SS | s, z | teeth nearly closed, lips spread | minimal jawOpen, mouthStretch + a little smile |
| nn | n, l | small opening | jawOpen 0.2, slight stretch |
| RR | r | lips rounded, slightly protruded | mouthFunnel + mouthPucker, small jawOpen |
| aa | a | wide open jaw | jawOpen 0.6, lower lip down |
| E | e | mid-open, spread | jawOpen 0.35, mouthStretch, a little smile |
| ih | i | small opening, strongly spread | jawOpen 0.2, mouthSmile + mouthStretch |
| oh | o | open and rounded | jawOpen 0.45, mouthFunnel |
| ou | u | small, strongly rounded and protruded | mouthPucker, mouthFunnel |
"""

from __future__ import annotations

from .expressions import _sym

__all__ = ["VISEME_NAMES", "VISEME_RECIPES", "VISEME_SET_SIZE"]

VISEME_SET_SIZE = 15  # including sil == neutral

VISEME_RECIPES: dict[str, dict[str, float]] = {
    "PP": _sym(mouthPress_=0.6, mouthRollLower=0.25, mouthRollUpper=0.2, jawOpen=0.1, mouthClose=0.1),
    "FF": _sym(mouthRollLower=0.7, mouthUpperUp_=0.3, jawOpen=0.1),
    "TH": _sym(jawOpen=0.15, mouthUpperUp_=0.15, mouthLowerDown_=0.2),
    "DD": _sym(jawOpen=0.2, mouthStretch_=0.2, mouthLowerDown_=0.2),
    "kk": _sym(jawOpen=0.25, mouthStretch_=0.3, mouthLowerDown_=0.15),
    "CH": _sym(mouthFunnel=0.5, mouthPucker=0.3, jawOpen=0.15, mouthUpperUp_=0.2, mouthLowerDown_=0.2),
    "SS": _sym(jawOpen=0.08, mouthStretch_=0.4, mouthSmile_=0.2, mouthUpperUp_=0.15, mouthLowerDown_=0.15),
    "nn": _sym(jawOpen=0.2, mouthStretch_=0.15, mouthUpperUp_=0.1),
    "RR": _sym(mouthFunnel=0.35, mouthPucker=0.3, jawOpen=0.15),
    "aa": _sym(jawOpen=0.6, mouthLowerDown_=0.3, mouthUpperUp_=0.1),
    "E": _sym(jawOpen=0.35, mouthStretch_=0.45, mouthSmile_=0.2, mouthUpperUp_=0.2, mouthLowerDown_=0.2),
    "ih": _sym(jawOpen=0.2, mouthSmile_=0.4, mouthStretch_=0.4, mouthUpperUp_=0.2),
    "oh": _sym(jawOpen=0.45, mouthFunnel=0.7, mouthPucker=0.2),
    "ou": _sym(jawOpen=0.15, mouthPucker=1.0, mouthFunnel=0.4),
}

VISEME_NAMES: tuple[str, ...] = tuple(VISEME_RECIPES)
