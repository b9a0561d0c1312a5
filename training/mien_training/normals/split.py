"""The fixed split of the cropped Yale B subjects into training and validation; never mixed.

Objective: a subject's images (all its lights) are either all training or all validation, so a method
evaluated on the validation subjects has never seen those faces. 23 subjects: 17 training, 6 validation.

How the validation subjects were chosen: every fourth subject of the sorted list of the 23, starting at the
second (indices 1, 5, 9, 13, 17, 21), fixed before any result was measured; it spreads them over the
capture order. Five of the six have all 64 point-light images, yaleB15 has 63.
"""

from __future__ import annotations

__all__ = ["ALL_SUBJECTS", "VALIDATION_SUBJECTS", "TRAIN_SUBJECTS", "split_of"]

ALL_SUBJECTS = ("yaleB01", "yaleB02", "yaleB03", "yaleB04", "yaleB05", "yaleB06", "yaleB07", "yaleB08",
                "yaleB09", "yaleB10", "yaleB11", "yaleB12", "yaleB13", "yaleB15", "yaleB16", "yaleB17",
                "yaleB18", "yaleB19", "yaleB20", "yaleB21", "yaleB22", "yaleB23", "yaleB24")
"""The 23 subjects of the release (subject 14 is absent)."""

VALIDATION_SUBJECTS = ("yaleB02", "yaleB06", "yaleB10", "yaleB15", "yaleB19", "yaleB23")
TRAIN_SUBJECTS = tuple(s for s in ALL_SUBJECTS if s not in VALIDATION_SUBJECTS)


def split_of(subject: str) -> str:
    """``"train"`` or ``"validation"``; KeyError for a subject outside the release."""
    if subject in VALIDATION_SUBJECTS:
        return "validation"
    if subject in TRAIN_SUBJECTS:
        return "train"
    raise KeyError(subject)
