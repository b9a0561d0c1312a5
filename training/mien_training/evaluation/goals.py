"""The goals of the chapter-5 GAN evaluation (issue 4), in one place: ``gan.evaluate``'s "Against the goals"
and ``gan.seed_spread_report`` check the same thresholds.

Units: decoupling in percent of pairs judged the same, specificity in mm, diversity as a ratio to the
training data's.
"""

from __future__ import annotations

__all__ = ["IDENTITY_DECOUPLING_MIN_PERCENT", "EXPRESSION_MARGIN_OVER_MAE_POINTS", "SPECIFICITY_MAX_RATIO_TO_MAE",
           "DIVERSITY_RATIO_RANGE", "identity_decoupling_met", "expression_margin_met", "specificity_met",
           "diversity_ratio_met"]

IDENTITY_DECOUPLING_MIN_PERCENT = 98.0      # "identity decoupling >= 98%"
EXPRESSION_MARGIN_OVER_MAE_POINTS = 10.0    # "expression decoupling well above the multilinear model"
SPECIFICITY_MAX_RATIO_TO_MAE = 1.02         # "specificity no worse than the multilinear model" (2% for sampling)
DIVERSITY_RATIO_RANGE = (0.8, 1.2)          # "diversity close to the training data's": each ratio within 20%


def identity_decoupling_met(percent: float) -> bool:
    return percent >= IDENTITY_DECOUPLING_MIN_PERCENT


def expression_margin_met(gan_minus_mae_points: float) -> bool:
    return gan_minus_mae_points >= EXPRESSION_MARGIN_OVER_MAE_POINTS


def specificity_met(gan_mm: float, mae_mm: float) -> bool:
    return gan_mm <= SPECIFICITY_MAX_RATIO_TO_MAE * mae_mm


def diversity_ratio_met(ratio: float) -> bool:
    return DIVERSITY_RATIO_RANGE[0] <= ratio <= DIVERSITY_RATIO_RANGE[1]
