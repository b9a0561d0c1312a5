"""Identities and their train / val / test split (by identity, fixed seeds).

Identity ids are 0..K-1 in this order: the complete-tensor train identities, val, test,
then the extra train identities (``SplitConfig.n_extra_train``, outside the complete tensor).
Codes are N(0, I) over the 100 ICT identity modes; the tensor/val/test codes come from the
random stream ``(seed, 0)`` and the extra ones from ``(seed, 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import SplitConfig

__all__ = ["IdentityTable", "make_identities", "SPLITS"]

SPLITS = ("train", "val", "test")


@dataclass(frozen=True, kw_only=True)
class IdentityTable:
    codes: np.ndarray       # (K, 100) float64 ICT identity weights
    split: np.ndarray       # (K,) str 'train' | 'val' | 'test'
    in_tensor: np.ndarray   # (K,) bool: has the complete 25 expressions

    @property
    def count(self) -> int:
        return int(self.codes.shape[0])

    def ids(self, split: str) -> np.ndarray:
        return np.nonzero(self.split == split)[0]

    @property
    def tensor_train_ids(self) -> np.ndarray:
        return np.nonzero((self.split == "train") & self.in_tensor)[0]


def make_identities(config: SplitConfig, *, n_modes: int = 100) -> IdentityTable:
    n_t = config.n_train + config.n_val + config.n_test
    a = np.random.default_rng([config.seed, 0]).standard_normal((n_t, n_modes))
    b = np.random.default_rng([config.seed, 1]).standard_normal((config.n_extra_train, n_modes))
    split = np.array(["train"] * config.n_train + ["val"] * config.n_val + ["test"] * config.n_test
                     + ["train"] * config.n_extra_train)
    in_tensor = np.r_[np.ones(n_t, bool), np.zeros(config.n_extra_train, bool)]
    return IdentityTable(codes=np.concatenate([a, b]), split=split, in_tensor=in_tensor)
