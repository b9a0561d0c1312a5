"""The identity preset of a bundle with constant terms (see ``corpus.presets`` for the expression presets)."""

from __future__ import annotations

import numpy as np

__all__ = ["generic_identity_code"]


def generic_identity_code(decoder, template: np.ndarray) -> np.ndarray:
    """Least-squares identity code of the generic ICT neutral (``template`` (n, 3) mm) at the
    neutral expression (w_exp = 0) of a constant-term decoder: the ``ict_generic`` preset."""
    t = decoder.numpy_tensors()
    basis, core = t["basis"].astype(np.float64), t["core"].astype(np.float64)
    a = basis @ core[:, 1:, 0]
    y = np.asarray(template, np.float64).reshape(-1) - t["mean"].astype(np.float64) - basis @ core[:, 0, 0]
    return np.linalg.lstsq(a, y, rcond=None)[0]
