"""Typed, frozen configuration of the chapter-5 GAN (thesis §5.3-§5.4.1, Appendix A.1).

Every dataclass is frozen and keyword-only. Values that the thesis fixes are cited next to
the field; values the thesis does not state (or that differ here because our corpus is
different) are marked "ours".

Units and conventions:

* the generator produces vertex positions in **mm** in the corpus frame (+y up, +z out of the
  face), template vertex order: ``vertices = reference + displacement``;
* the discriminator sees the geometry image of the generated/real mesh **normalised**:
  ``(I(vertices) - I(reference)) / DiscriminatorConfig.input_scale_mm`` (uncovered pixels 0),
  so that the instance noise ``sigma = 0.1`` (thesis §5.4.1) and the WGAN-GP unit gradient norm
  act on an O(1) signal (0.1 of the normalised scale = ``0.1 * input_scale_mm`` mm).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

__all__ = [
    "FACTORS",
    "ABLATIONS",
    "GeneratorConfig",
    "DiscriminatorConfig",
    "LossConfig",
    "LabelConfig",
    "OptimConfig",
    "GanConfig",
    "gan_config_to_dict",
    "gan_config_from_dict",
    "parse_factor_dims",
    "REMOVED_SETTINGS",
]

#: latent factors, in the order in which their codes are concatenated into ``z``
FACTORS: tuple[str, ...] = ("identity", "expression", "viseme", "noise")
#: labelled (classified) factors
LABELLED_FACTORS: tuple[str, ...] = ("identity", "expression", "viseme")
#: ablations of thesis Table 5.1 that this project trains
ABLATIONS: tuple[str, ...] = ("none", "no_feature_loss", "no_laplacian", "no_expression_classifier")


@dataclass(frozen=True, kw_only=True)
class GeneratorConfig:
    """MLP generator (thesis Appendix A.1 (a)): z -> Linear -> LReLU(0.2) -> Linear -> 3 n_v.

    ``factor_dims``: thesis §5.4.1 uses (z_id, z_exp, z_noise) = (65, 15, 5); we use
    z_exp = 20 and add z_vis = 10 for the viseme factor of §5.4.6 (ours). The thesis' own
    identity / expression / viseme model (§5.4.6) uses (50, 50, 50, 5): ``--factor-dims
    identity=50,expression=50,viseme=50,noise=5`` (``parse_factor_dims``). Measured with pair_id's
    settings (``reports/gan_factor_dims.md``, _probe.md): it delays the identity code's take-over of
    the expression part (56.1% vs 89.4% at step 900) but does not prevent it (83.6% vs 76.0% at
    2400); at 2400 Dec-Id 85.6 vs 79.8 and Dec-Exp 44.8 vs 41.5, but 3.7 points over chance
    against the control's 6.3, and the neutral label codes' expression part is 5.93 vs 3.94 mm.
    ``displacement_scale_mm``: the last linear layer outputs displacements in units of this
    many mm (ours; keeps the network's output O(1), same scale as the discriminator input).
    """

    factor_dims: tuple[tuple[str, int], ...] = (("identity", 65), ("expression", 20), ("viseme", 10), ("noise", 5))
    hidden: int = 512                 # thesis Appendix A.1
    leaky_slope: float = 0.2          # thesis Appendix A.1 ("Leaky ReLU with a slope of 0.2")
    displacement_scale_mm: float = 8.0  # ours (train displacement std from the mean face: 6.7 mm)
    # ours (None = off, as the thesis): project the generator's faces, inside the network and during training,
    # onto the training faces' principal subspace whose rank is the smallest that reconstructs the validation
    # faces to this rms (mm; gan/output_subspace.py, 0.1 there), so the critic only sees in-subspace faces.
    # Motivation: applied after training to the shipped generator (step 7000) that projection raised Dec-Id
    # 84.7 -> 95.0 and lowered specificity 4.51 -> 4.05 mm (reports/gan_output_subspace.md). Measured in training
    # (0.1 mm, rank 178; a fork of the control at step 2400, reports/gan_subspace_training.md, _steps.md): against the
    # control projected after training at step 3900, diversity 14.14 vs 12.62 mm (data 14.37), specificity 4.04 vs
    # 4.28 mm, landmark RMSE 3.75 vs 4.79 mm, Dec-Exp 44.5 vs 37.7 (chance 20.8 vs 23.0), GT expression ratio 0.82 vs
    # 0.86, but Dec-Id 79.9 vs 96.8 (73.0 / 77.6 at 3300 / 3600: the expression code moves identity). Resumed to
    # 4200 / 4500 (reports/gan_subspace_training_late.md) Dec-Id recovers to 90.8 / 92.4, landmark RMSE 3.56 / 3.43 mm,
    # specificity 4.10 / 4.04 mm, Dec-Exp 45.9 / 41.5 (chance 21.1 / 22.4); the shipped bundle had 95.0 / 44.2. Resumed
    # to 7000 (reports/gan_subspace_training_7000.md): from 5400 on Dec-Id 94.6-97.5, Dec-Exp 60.1-69.0 (chance
    # 14.8-22.0), specificity 3.86-4.16 mm, landmark RMSE 3.06-3.22 mm; step 6000 ships as ict-gan.
    output_subspace_tolerance_mm: float | None = None

    @property
    def dims(self) -> dict[str, int]:
        return dict(self.factor_dims)

    @property
    def latent_dim(self) -> int:
        return sum(d for _, d in self.factor_dims)


def parse_factor_dims(text: str) -> tuple[tuple[str, int], ...]:
    """``"identity=50,expression=50,viseme=50,noise=5"`` -> ``GeneratorConfig.factor_dims``. Every
    factor of ``FACTORS`` once, in that order (the critic's heads and the label codes are keyed by
    them), each a positive width."""
    out = []
    for item in (t.strip() for t in text.split(",") if t.strip()):
        name, sep, width = item.partition("=")
        if not sep or not width.strip().isdigit() or int(width) <= 0:
            raise ValueError(f"factor width {item!r}: expected name=positive integer")
        out.append((name.strip(), int(width)))
    names = tuple(n for n, _ in out)
    if names != FACTORS:
        raise ValueError(f"factor dims must name {', '.join(FACTORS)} once each, in that order; got {', '.join(names) or 'none'}")
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class DiscriminatorConfig:
    """Geometry mapping + DC-GAN-like conv net (thesis Appendix A.1 (b)).

    Shared blocks 16@32², 32@16²; each branch (real/fake, identity, expression, viseme)
    64@8², 128@4², flatten 2048, linear. Conv 3x3, stride 2 (ours: the table gives the
    kernel and the output sizes; stride 2 with padding 1 produces them), LReLU 0.2.
    """

    image_size: int = 64                          # thesis §5.4.1
    shared_channels: tuple[int, ...] = (16, 32)   # thesis Appendix A.1
    branch_channels: tuple[int, ...] = (64, 128)  # thesis Appendix A.1
    leaky_slope: float = 0.2                      # thesis Appendix A.1
    input_scale_mm: float = 8.0                   # ours, see the module docstring (data std 6.7 mm)
    instance_noise: float = 0.1                   # thesis §5.4.1 (sigma, on the normalised input)
    # ours: conv blocks of the same-identity pair critic (``gan/pair_critic.py``), used when
    # ``LossConfig.lambda_pair`` > 0; four stride-2 blocks take 64^2 to 4^2 (128 x 16 = 2048 features,
    # the branch size of Appendix A.1)
    pair_channels: tuple[int, ...] = (32, 64, 128, 128)


@dataclass(frozen=True, kw_only=True)
class LossConfig:
    """Loss weights (thesis eq. 5.6, 5.8, §5.4.1)."""

    lambda_c: float = 0.1     # thesis §5.4.1, eq. 5.6 (D classification)
    lambda_1: float = 1.0     # thesis §5.4.1, eq. 5.8 (G adversarial)
    lambda_2: float = 1.0     # thesis §5.4.1, eq. 5.8 (G classification)
    lambda_3: float = 0.5     # thesis §5.4.1, eq. 5.8 (G feature loss)
    lambda_4: float = 100.0   # thesis §5.4.1, eq. 5.8 (Laplacian regulariser)
    gp_weight: float = 10.0   # Gulrajani et al. 2017 default (the thesis uses WGAN-GP, weight not stated)
    # the penalty is estimated on this many of the batch's interpolates (ours, CPU budget: the double
    # backward through the convolutions is the most expensive part of a step; None = whole batch)
    gp_samples: int | None = 16
    laplacian: str = "cotangent"   # thesis eq. 5.12: cotangent Laplace-Beltrami [Meyer et al. 2003]
    # how the per-vertex terms ||(L d)_i||^2 are averaged (ours: the thesis gives ||Lv||^2 without a
    # normalisation): "area" weights vertex i by its lumped area M_i / sum M (the L2 norm over the
    # surface); "vertex" (runs before 2026-12-13) averages uniformly, which on this template is 97%
    # determined by the 1% smallest-area vertices and left 1.44 mm rms vertex-level noise in the
    # generated faces unpunished (reports/gan_laplacian.md, evaluation region). Configs saved without this key are
    # read as "vertex" (``gan_config_from_dict``).
    laplacian_weighting: str = "area"
    # the Laplacian is applied to displacements in units of ``laplacian_unit_mm`` (ours). With the
    # area weighting and 2.1 mm the energy of the real train displacements (from the mean face) is
    # 4.44e-2 / 2.1^2 = 1.01e-2 (256 faces, reports/gan_laplacian.md), i.e. lambda_4 * E = 1 on real data; with the "vertex" weighting the runs
    # before 2026-12-13 used 20 mm for the same lambda_4 * E = 1 (3.97 / 400 = 0.0099).
    laplacian_unit_mm: float = 2.1
    # ours (not in the thesis; 0 = off, as the thesis): weight of the same-identity pair critic's
    # adversarial term in the generator loss (``gan/pair_critic.py``), and pairs per batch
    lambda_pair: float = 0.0
    pair_count: int = 16


@dataclass(frozen=True, kw_only=True)
class LabelConfig:
    """Which corpus samples carry which GAN label (see ``gan/labels.py``; ours)."""

    expression_min_intensity: int = 3          # emotion samples of intensity >= 3 (of 1..4) + neutral
    expression_label_fraction: float = 0.08    # fraction of train samples with an expression label (thesis: 7%)
    viseme_label_fraction: float | None = None  # None: every viseme sample (+ sil on neutral) is labelled
    seed: int = 5


@dataclass(frozen=True, kw_only=True)
class OptimConfig:
    """Optimisation (thesis §5.4.1)."""

    lr: float = 2e-4                      # thesis §5.4.1
    betas: tuple[float, float] = (0.9, 0.999)  # thesis §5.4.1 (beta1 = 0.9, beta2 = 0.999)
    batch_size: int = 64                  # thesis §5.4.1
    d_steps_per_g_step: int = 3           # thesis §5.4.1
    steps: int = 3000                     # G steps (ours: CPU budget; the thesis trains 200 epochs)
    seed: int = 0
    threads: int = 2
    # off: on the 2-core CPU (critic trunk + 1 branch, batch 64, fwd+bwd) 86 ms with bf16 autocast vs 77 ms fp32
    # (no bf16 matrix units; a channels_last memory format, 91 ms, was removed)
    bf16_autocast: bool = False
    checkpoint_every_s: float = 180.0
    log_every: int = 10
    eval_every: int = 250
    keep_steps: tuple[int, ...] = ()      # also keep checkpoint_step<k>.pt at these G steps


@dataclass(frozen=True, kw_only=True)
class GanConfig:
    """Everything that defines one GAN run."""

    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    discriminator: DiscriminatorConfig = field(default_factory=DiscriminatorConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    ablation: str = "none"

    def __post_init__(self) -> None:
        if self.ablation not in ABLATIONS:
            raise ValueError(f"ablation must be one of {ABLATIONS}, got {self.ablation!r}")


def gan_config_to_dict(config: GanConfig) -> dict:
    """JSON-able dict of a GanConfig (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


def settings_beyond_defaults(config: GanConfig) -> dict[str, object]:
    """The model-defining settings of ``config`` that differ from ``GanConfig``'s defaults, as
    ``"section.field": value`` (sections generator, discriminator, loss, labels; the optimiser's and the
    ablation are left out), so a report can say what a run is beyond its row's name."""
    got, base = gan_config_to_dict(config), gan_config_to_dict(GanConfig())
    return {f"{sec}.{k}": v for sec in ("generator", "discriminator", "loss", "labels")
            for k, v in got[sec].items() if base[sec].get(k) != v}


def _tuplify(x):
    if isinstance(x, list):
        return tuple(_tuplify(v) for v in x)
    return x


def _legacy_loss(loss: dict) -> dict:
    """A saved loss section without ``laplacian_weighting`` comes from a run that averaged the
    Laplacian over vertices (with its own ``laplacian_unit_mm``, 20 mm by then)."""
    if loss and "laplacian_weighting" not in loss:
        return {"laplacian_unit_mm": 20.0, **loss, "laplacian_weighting": "vertex"}
    return loss


#: a removed setting that did nothing while its experiment was off: any saved value reads
ANY_VALUE = object()
#: settings of experiments that were measured worse, off by default and removed (git keeps their code and the
#: reports/ that measured them), by config section: field -> its "off" value. The same-expression pair critic,
#: neutral anchor critic, nearest-class-mean judge (+ linear neutraliser), critic-only expression class
#: ``other``, generated-class heads, identity-phase classification weight, class-head cutout, and the critic's
#: channels_last memory format (measured slower).
REMOVED_SETTINGS: dict[str, dict[str, object]] = {
    "discriminator": {"channels_last": False, "class_cutout_px": 0, "generated_class_heads": ()},
    "loss": {"lambda_2_identity": None, "lambda_pair_expression": 0.0, "lambda_neutral": 0.0,
             "neutral_count": ANY_VALUE, "lambda_nearest_mean": 0.0, "nearest_mean_temperature_mm2": ANY_VALUE,
             "nearest_mean_margin_quantile": ANY_VALUE, "nearest_mean_expression_from": ANY_VALUE,
             "nearest_mean_factors": ANY_VALUE},
    "labels": {"expression_other_kinds": (), "expression_other_fraction": ANY_VALUE},
}


def _without_removed(section: str, d: dict) -> dict:
    """``d`` (a saved config section) without the removed settings of ``REMOVED_SETTINGS``; a ``ValueError``
    when one holds other than its off value (the run used an experiment this code no longer has)."""
    removed = REMOVED_SETTINGS.get(section, {})
    on = [f"{section}.{k} = {d[k]!r} (off: {off!r})" for k, off in removed.items()
          if k in d and off is not ANY_VALUE and _tuplify(d[k]) != off]
    if on:
        raise ValueError(f"the config turns on removed experiments: {'; '.join(on)}; read or train it with the "
                         "code of a commit before they were removed (git history)")
    return {k: v for k, v in d.items() if k not in removed}


def gan_config_from_dict(data: dict) -> GanConfig:
    """Inverse of :func:`gan_config_to_dict`. Keys of no field are ignored; a setting of ``REMOVED_SETTINGS`` is
    dropped when it holds its off value and refused (``ValueError``) otherwise. A loss section saved before the
    area-weighted Laplacian existed reads as what those runs used ("vertex", 20 mm)."""
    def build(cls, section):
        d = _without_removed(section, data.get(section, {}))
        if section == "loss":
            d = _legacy_loss(d)
        return cls(**{f.name: _tuplify(d[f.name]) for f in dataclasses.fields(cls) if f.name in d})

    return GanConfig(
        generator=build(GeneratorConfig, "generator"),
        discriminator=build(DiscriminatorConfig, "discriminator"),
        loss=build(LossConfig, "loss"),
        labels=build(LabelConfig, "labels"),
        optim=build(OptimConfig, "optim"),
        ablation=data.get("ablation", "none"),
    )
