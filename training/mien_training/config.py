"""Typed, frozen configuration of the corpus, the heightmap, augmentation and baselines.

Every config is a frozen, keyword-only dataclass; ``config_digest`` gives a stable hash of
one (used as the on-disk cache key). Sizes of the default corpus and of the ``small`` test
corpus are documented on :class:`CorpusConfig`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from . import DEFAULT_CACHE_DIR, default_ict_path

__all__ = [
    "SplitConfig",
    "SampleConfig",
    "TransferConfig",
    "AlignConfig",
    "CorpusConfig",
    "HeightmapSpec",
    "AugmentConfig",
    "BaselineConfig",
    "config_digest",
    "config_to_dict",
]


@dataclass(frozen=True, kw_only=True)
class SplitConfig:
    """Identities and their split. Splits are BY IDENTITY.

    Identity codes are drawn from N(0, I) over the 100 ICT identity modes. The identities
    of the complete tensor (train, val, test) come from the stream ``seed_sequence=(seed, 0)``
    and the extra train identities (outside the complete tensor) from ``(seed, 1)``, so that
    changing ``n_extra_train`` never changes the tensor / val / test identities.
    """

    n_train: int = 100          # identities of the complete identity x expression tensor
    n_val: int = 10
    n_test: int = 20
    n_extra_train: int = 100    # more train identities, without the complete 25 expressions
    seed: int = 2020


@dataclass(frozen=True, kw_only=True)
class SampleConfig:
    """Which expressions each identity gets (see ``corpus.expressions`` for the recipes).

    Tensor identities (train/val/test) get all 25 BU-3DFE-like expressions (neutral + six
    emotions x four intensities) plus a random subset of single ARKit units, of visemes and
    a few random sparse mixtures (unlabelled). Extra train identities get neutral, a random
    subset of the 24 emotion samples, a few ARKit units / visemes and mixtures: the
    incomplete, partly labelled data the multilinear autoencoder is meant to exploit.
    ``None`` for a count means "all of them".
    """

    intensities: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
    arkit_intensity: float = 0.8
    arkit_per_identity: int | None = 12
    visemes_per_identity: int | None = 6
    mixtures_per_identity: int = 8
    extra_emotions_per_identity: int = 6
    extra_arkit_per_identity: int = 4
    extra_visemes_per_identity: int = 2
    extra_mixtures_per_identity: int = 6
    mixture_units: tuple[int, int] = (3, 6)          # inclusive range of active units
    mixture_weight: tuple[float, float] = (0.2, 1.0)  # U(lo, hi) per active unit
    seed: int = 7


@dataclass(frozen=True, kw_only=True)
class TransferConfig:
    """How generic ICT expression deltas become identity-specific.

    ``method="deformation_transfer"``: per-triangle deformation gradients of generic
    neutral -> generic expression (Sumner & Popovic 2004) applied to each identity and solved
    as a Poisson system (Botsch et al. 2006's gradient-domain form), one sparse LU per
    identity reused for all 53 units. ``method="additive"`` skips it (identity-independent
    deltas: the plain ICT model), useful for ablations.

    Vertices of the head/neck part (9409-11247) that no ARKit unit moves by more than
    ``pin_motion_mm`` are pinned (Dirichlet) to identity neutral + generic delta.
    """

    method: str = "deformation_transfer"
    pin_motion_mm: float = 0.05


@dataclass(frozen=True, kw_only=True)
class AlignConfig:
    """Generalized Procrustes (rotation + translation, no scale: sizes stay in mm)."""

    max_iter: int = 50
    tol_mm: float = 1e-6          # stop when the mean shape moves less than this (RMS, mm)
    rigid_motion_mm: float = 0.05  # rigid set: ICT rigid vertices that no unit moves by more,
    #                                 above the nose tip (landmark 30): the skull, not the neck


@dataclass(frozen=True, kw_only=True)
class CorpusConfig:
    """The whole corpus.

    Default ("full"): 230 identities (100 tensor-train + 10 val + 20 test + 100 extra
    train); per tensor identity 25 + 12 + 6 + 8 = 51 samples, per extra identity
    1 + 6 + 4 + 2 + 6 = 19 samples: 130 x 51 + 100 x 19 = 8530 samples x 9409 x 3 float32
    = 963 MB, memory-mapped from the cache. ``CorpusConfig.small()`` is the test corpus
    (8 identities, a few hundred samples, seconds to build).
    """

    ict_path: Path = field(default_factory=default_ict_path)
    split: SplitConfig = field(default_factory=SplitConfig)
    samples: SampleConfig = field(default_factory=SampleConfig)
    transfer: TransferConfig = field(default_factory=TransferConfig)
    align: AlignConfig = field(default_factory=AlignConfig)
    cache_dir: Path | None = DEFAULT_CACHE_DIR  # None: build in memory, never cache

    @classmethod
    def small(cls, *, ict_path: Path | None = None, cache_dir: Path | None = DEFAULT_CACHE_DIR) -> "CorpusConfig":
        """Tiny corpus for tests: 4 tensor-train, 1 val, 2 test, 1 extra identity."""
        return cls(
            ict_path=ict_path if ict_path is not None else default_ict_path(),
            split=SplitConfig(n_train=4, n_val=1, n_test=2, n_extra_train=1, seed=2020),
            samples=SampleConfig(arkit_per_identity=4, visemes_per_identity=2, mixtures_per_identity=2,
                                 extra_emotions_per_identity=3, extra_arkit_per_identity=2,
                                 extra_visemes_per_identity=1, extra_mixtures_per_identity=2),
            cache_dir=cache_dir,
        )


@dataclass(frozen=True, kw_only=True)
class HeightmapSpec:
    """docs/heightmap.md: orthographic depth image looking down -z, values in [0, 1]."""

    resolution: int = 128
    center_mm: tuple[float, float] = (0.0, 0.0)
    extent_mm: float = 220.0
    z_near_mm: float = 130.0
    z_far_mm: float = -20.0

    def to_manifest(self) -> dict:
        """The bundle manifest's ``"heightmap"`` object (docs/bundle-format.md)."""
        return {"resolution": int(self.resolution), "center_mm": [float(self.center_mm[0]), float(self.center_mm[1])],
                "extent_mm": float(self.extent_mm), "z_near_mm": float(self.z_near_mm),
                "z_far_mm": float(self.z_far_mm)}

    @classmethod
    def from_manifest(cls, d: dict) -> "HeightmapSpec":
        return cls(resolution=int(d["resolution"]), center_mm=(float(d["center_mm"][0]), float(d["center_mm"][1])),
                   extent_mm=float(d["extent_mm"]), z_near_mm=float(d["z_near_mm"]), z_far_mm=float(d["z_far_mm"]))


@dataclass(frozen=True, kw_only=True)
class AugmentConfig:
    """Encoder-input augmentation (thesis 3.4.2 plus raw-scan-like corruptions).

    ``rotation_axes="one"``: one of yaw/pitch/roll is drawn and rotated by U(-max, max)
    (the thesis' wording); ``"all"``: three independent angles.
    """

    max_rotation_deg: float = 10.0
    rotation_axes: str = "one"
    scale_range: tuple[float, float] = (0.95, 1.05)
    depth_noise_mm: float = 0.3          # Gaussian noise sigma on covered pixels (mm)
    p_holes: float = 0.5
    holes: tuple[int, int] = (1, 4)      # inclusive range of blobs per image
    hole_radius_px: tuple[float, float] = (2.0, 9.0)
    p_neck: float = 0.5
    p_shoulders: float = 0.3
    p_hair: float = 0.5
    hair_strips: tuple[int, int] = (1, 6)
    hair_width_mm: tuple[float, float] = (4.0, 18.0)
    hair_offset_mm: tuple[float, float] = (1.0, 12.0)  # height of a strip above the skin


@dataclass(frozen=True, kw_only=True)
class BaselineConfig:
    """Ranks of the classic baselines (thesis Table 3.3 row 65/20)."""

    rank_identity: int = 65
    rank_expression: int = 20
    rank_vertex: int = 256
    hooi_max_iter: int = 20
    hooi_tol: float = 1e-7


def config_to_dict(cfg) -> dict:
    """JSON-able dict of a (nested) config dataclass; paths become strings."""

    def conv(v):
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, Path):
            return str(v)
        if isinstance(v, tuple | list):
            return [conv(x) for x in v]
        return v

    return conv(cfg)


def config_digest(cfg, *, exclude: tuple[str, ...] = ("cache_dir", "ict_path"), extra: str = "") -> str:
    """Short stable hash of a config (top-level fields in ``exclude`` ignored)."""
    d = config_to_dict(cfg)
    for k in exclude:
        d.pop(k, None)
    s = json.dumps(d, sort_keys=True) + extra
    return hashlib.sha256(s.encode()).hexdigest()[:16]
