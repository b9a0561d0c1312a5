"""Which corpus samples carry which GAN label (identity, expression, viseme); ours.

The thesis (§5.4.2) labels identity on every mesh and expression (7 basic emotions incl.
neutral) on a few frames only (about 7 % of the data). Our corpus (reports/corpus.md) is
synthetic and fully labelled, so we *choose* a comparable sparse labelling:

* identity: every train sample, class = rank of its corpus ``identity_id`` among the 200 train
  identities (val/test identities have no identity class: they are never seen in training);
* expression: 7 classes (neutral, anger, disgust, fear, happiness, sadness, surprise). Candidates
  are the neutral samples and the emotion samples of intensity >= ``expression_min_intensity``
  (3 of 1..4: clearly expressed); in the train split a random subset of them is labelled so that
  ``expression_label_fraction`` (8 %) of all train samples carry an expression label. In val/test
  every candidate is labelled (used only to measure classification accuracy on unseen identities);
* viseme: 15 classes, ``sil`` (on the neutral samples) + the corpus' 14 visemes (on the viseme
  samples); all of them labelled (``viseme_label_fraction`` None) or a random fraction of the train ones.

Label arrays are (N,) int64 over all corpus samples, -1 = unlabelled. Class weights for the
imbalanced real-data classification follow King & Zeng (2001): w_c = tau_c / ybar_c with the
population fractions tau_c taken uniform (1/K) and ybar_c the labelled train fraction of class c.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import LabelConfig

__all__ = ["EXPRESSION_CLASSES", "VISEME_CLASSES", "NEUTRAL_CODES", "GanLabels", "select_labels", "king_zeng_weights"]

EXPRESSION_CLASSES: tuple[str, ...] = ("neutral", "anger", "disgust", "fear", "happiness", "sadness", "surprise")
VISEME_CLASSES: tuple[str, ...] = ("sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "ih", "oh", "ou")
#: the class of each factor that means "no expression": its label code makes the neutral face
NEUTRAL_CODES: dict[str, str] = {"expression": "neutral", "viseme": "sil"}


@dataclass(frozen=True, kw_only=True)
class GanLabels:
    """Labels of all corpus samples (index = corpus sample index)."""

    train_index: np.ndarray           # (n_train,) corpus indices of the train split
    identity: np.ndarray              # (N,) int64 in 0..n_id-1, -1 outside train
    expression: np.ndarray            # (N,) int64 in 0..6 or -1
    viseme: np.ndarray                # (N,) int64 in 0..14 or -1
    split: np.ndarray                 # (N,) str
    names: dict[str, tuple[str, ...]]  # class names per factor ("identity": corpus ids as str)
    def of(self, factor: str) -> np.ndarray:
        return {"identity": self.identity, "expression": self.expression, "viseme": self.viseme}[factor]

    def class_count(self, factor: str) -> int:
        """Outputs of the critic's head of ``factor``: one per class (label code)."""
        return len(self.names[factor])

    def counts(self, factor: str) -> np.ndarray:
        """(K,) labelled train samples per class of the critic's head (``class_count``)."""
        lab = self.of(factor)[self.train_index]
        return np.bincount(lab[lab >= 0], minlength=self.class_count(factor))


def king_zeng_weights(counts: np.ndarray) -> np.ndarray:
    """Prior-correction class weights w_c = tau_c / ybar_c (King & Zeng 2001), tau uniform.

    Classes without samples get weight 0. The weighted mean of w over the labelled samples is 1.
    """
    counts = np.asarray(counts, np.float64)
    k = int((counts > 0).sum())
    ybar = counts / max(counts.sum(), 1.0)
    return np.where(counts > 0, (1.0 / max(k, 1)) / np.maximum(ybar, 1e-300), 0.0)


def select_labels(corpus, *, config: LabelConfig = LabelConfig()) -> GanLabels:
    """GAN labels of a ``mien_training.corpus.build.Corpus`` (see the module docstring)."""
    split = np.asarray(corpus.split).astype(str)
    n = split.shape[0]
    ident = np.asarray(corpus.identity_id, np.int64)
    emo = np.asarray(corpus.emotion, np.int64)
    inten = np.asarray(corpus.intensity, np.int64)
    kind = np.asarray(corpus.kind).astype(str)
    lab = np.asarray(corpus.expression_label, np.int64)
    names = list(corpus.expression_names)
    rng = np.random.default_rng(config.seed)
    train = split == "train"
    train_index = np.nonzero(train)[0]

    ids = np.unique(ident[train])
    identity = np.full(n, -1, np.int64)
    identity[train] = np.searchsorted(ids, ident[train])

    cand = (emo == 0) | ((emo > 0) & (inten >= config.expression_min_intensity))
    expression = np.full(n, -1, np.int64)
    expression[cand & ~train] = emo[cand & ~train]
    tc = np.nonzero(cand & train)[0]
    k = min(len(tc), int(round(config.expression_label_fraction * train.sum())))
    pick = np.sort(rng.choice(tc, size=k, replace=False))
    expression[pick] = emo[pick]

    viseme = np.full(n, -1, np.int64)
    vis_of_name = {f"viseme:{v}": i for i, v in enumerate(VISEME_CLASSES)}
    for i in np.nonzero(kind == "viseme")[0]:
        nm = names[lab[i]] if lab[i] >= 0 else ""
        if nm in vis_of_name:
            viseme[i] = vis_of_name[nm]
    viseme[emo == 0] = 0   # sil = neutral
    if config.viseme_label_fraction is not None:
        tv = np.nonzero((viseme >= 0) & train)[0]
        keep = rng.choice(tv, size=int(round(config.viseme_label_fraction * train.sum())), replace=False)
        drop = np.setdiff1d(tv, keep)
        viseme[drop] = -1
    return GanLabels(train_index=train_index, identity=identity, expression=expression, viseme=viseme,
                     split=split, names={"identity": tuple(str(i) for i in ids), "expression": EXPRESSION_CLASSES,
                                         "viseme": VISEME_CLASSES})
