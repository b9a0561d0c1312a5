"""Training of the chapter-5 GAN (thesis §5.3.3, §5.4.1) and its CLI.

    python -m mien_training.gan.train --run runs/gan/full [--resume | --fork-from CHECKPOINT] [--steps N]
        [--ablation none|no_feature_loss|no_laplacian|no_expression_classifier] [--keep-steps 1500,...]
        [--bf16] [--lambda-3 W] [--lambda-pair W] [--factor-dims DIMS] [--output-subspace-tolerance MM]
        [--device cpu|cuda]

One *step* = one generator update preceded by ``d_steps_per_g_step`` (3) critic updates
(thesis §5.4.1). Per step the labelled factor f cycles identity -> expression -> viseme (the
thesis' alternation of §5.3.3 extended to three factors): the batch's f-codes are fixed label
codes T^f[c] (c uniform over the classes), the other factors get prior codes N(0, I); samples come
in pairs (2k, 2k+1) that share the prior code of one other labelled factor g (g alternating over
pairs) and differ in everything else. The generator minimises (eq. 5.8)

    lambda_1 (-E[D(G(z))]) + lambda_2 CE(C_f(G(z)), c) + lambda_3 sum_g L_FEAT^g + lambda_4 L_reg,

the critic minimises (eq. 5.6, WGAN-GP)

    E[D(fake)] - E[D(real)] + gp E[(|grad| - 1)^2] + lambda_C sum_f CE_w(C_f(real), label_f),

with King & Zeng class weights, unlabelled real samples ignored, and the critic's fakes drawn by the
same sampler. Real batches: uniform over the train split. Instance noise sigma on every
critic input (real, fake, G step). With ``LossConfig.lambda_pair`` > 0 (ours) a same-identity pair
critic P (``gan/pair_critic.py``) takes one WGAN-GP step after each critic step, on ``pair_count``
real pairs (two samples of one identity) and as many generated pairs (shared prior z_id, everything
else independent), and the generator adds ``lambda_pair * (-E[P(fake pairs)])``. With
``GeneratorConfig.output_subspace_tolerance_mm`` (ours) every generated face is projected onto the
training faces' principal subspace inside the network (``gan/output_subspace.py``). Ablations (thesis Table 5.1): ``no_feature_loss`` (lambda_3 = 0),
``no_laplacian`` (lambda_4 = 0), ``no_expression_classifier`` (no C_exp head: no expression
classification and no expression feature loss; z_exp stays an unlabelled input). Experiments measured
worse were removed (``config.REMOVED_SETTINGS``; git keeps them).

Everything random comes from one ``torch.Generator`` stored in the checkpoint, so ``--resume``
continues bit-exactly. That generator stays on the CPU when the networks train on a GPU (``--device
cuda``; ``gan/random_draws.py``): the draws are the same on either device, the arithmetic is not, so a
GPU run follows the CPU run's random stream but not its numbers, and a run can be resumed on the other
device. Checkpoints: ``checkpoint.pt`` every ``checkpoint_every_s`` seconds and at
the end (also on SIGTERM), plus ``checkpoint_step<k>.pt`` at ``keep_steps``. The step target can be
changed while a run is going by writing an integer to ``run_dir/target_steps``. Metrics: ``metrics.jsonl`` (one JSON
object per logged step; ``"kind": "train"`` or ``"eval"``), ``log.txt`` (stdout).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .checkpoint import (GanMeta, checkpoint_meta, checkpoint_path, history_path, load_checkpoint, run_dir_of,
                         run_history, save_checkpoint)
from .config import LABELLED_FACTORS, GanConfig, LossConfig, gan_config_to_dict, parse_factor_dims
from .discriminator import Discriminator
from .fork import fork_critic_state
from .generator import Generator
from .labels import GanLabels, king_zeng_weights, select_labels
from .losses import (LaplacianRegularizer, critic_wasserstein, feature_loss, generator_adversarial,
                     gradient_penalty, weighted_cross_entropy)
from .pair_critic import PairCritic, pair_input, same_identity_pairs

__all__ = ["TrainData", "load_training_data", "effective_loss", "Trainer", "main"]

# the same-identity pair critic's log tag and checkpoint keys (critic weights, optimiser)
PAIR_LOG_TAG = "pair"
PAIR_STATE_KEYS = ("pair_critic", "opt_p")


@dataclass(frozen=True, kw_only=True)
class TrainData:
    """What training needs; ``vertices`` may be a memmap (N, n_v, 3) float32 mm."""

    vertices: np.ndarray
    labels: GanLabels
    reference: np.ndarray      # (n_v, 3) float32 mm: mean train face
    triangles: np.ndarray      # (T, 3) int64
    uv: np.ndarray             # (n_v, 2) float64, harmonic parameterisation
    corpus_cache_key: str


def mean_face(vertices: np.ndarray, index: np.ndarray, *, chunk: int = 500) -> np.ndarray:
    acc = np.zeros(vertices.shape[1:], np.float64)
    for s in range(0, len(index), chunk):
        acc += np.asarray(vertices[np.sort(index[s:s + chunk])], np.float64).sum(0)
    return (acc / max(len(index), 1)).astype(np.float32)


def load_training_data(*, config: GanConfig) -> TrainData:
    """The cached default corpus (``cached_corpus.load_cached_corpus``), GAN labels,
    mean train face and harmonic UVs of the template."""
    from mien_training.config import CorpusConfig
    from mien_training.corpus.build import build_corpus
    from mien_training.cached_corpus import load_cached_corpus

    from .uv_parameterization import harmonic_uv

    cc = CorpusConfig()
    corpus = load_cached_corpus(cc) or build_corpus(config=cc)
    labels = select_labels(corpus, config=config.labels)
    tpl = corpus.template
    tris = np.asarray(tpl.triangles, np.int64)
    uv = harmonic_uv(np.asarray(tpl.positions, np.float64), tris).uv
    ref = mean_face(corpus.vertices, labels.train_index)
    key = Path(str(corpus.cache_path)).name if getattr(corpus, "cache_path", None) else "unknown"
    return TrainData(vertices=corpus.vertices, labels=labels, reference=ref, triangles=tris, uv=uv,
                     corpus_cache_key=key)


def effective_loss(config: GanConfig) -> LossConfig:
    """Loss weights after the ablation."""
    lc = config.loss
    if config.ablation == "no_feature_loss":
        return dataclasses.replace(lc, lambda_3=0.0)
    if config.ablation == "no_laplacian":
        return dataclasses.replace(lc, lambda_4=0.0)
    return lc


def _heads(config: GanConfig) -> tuple[str, ...]:
    if config.ablation == "no_expression_classifier":
        return tuple(f for f in LABELLED_FACTORS if f != "expression")
    return LABELLED_FACTORS


class Trainer:
    """Models, optimisers, fixed codes and the training step (see the module docstring)."""

    def __init__(self, *, config: GanConfig, data: TrainData, fit_output_subspace: bool = True,
                 device: str | torch.device = "cpu") -> None:
        self.config = config
        self.data = data
        # where the networks train (``--device``); the random draws stay on the CPU (gan/random_draws.py)
        self.device = torch.device(device)
        self.loss_cfg = effective_loss(config)
        oc = config.optim
        self.gen = torch.Generator().manual_seed(oc.seed)
        torch.manual_seed(oc.seed)   # module initialisation
        self.heads = _heads(config)
        names = data.labels.names
        self.n_classes = {f: data.labels.class_count(f) for f in self.heads}
        self.G = Generator(reference=data.reference, config=config.generator)
        # the output subspace of GeneratorConfig.output_subspace_tolerance_mm; fit_output_subspace=False when a
        # checkpoint is loaded next: ``load`` takes the saved one (or fits it for a fork of a plain checkpoint)
        self.output_subspace_fit: dict[str, float] | None = None
        if config.generator.output_subspace_tolerance_mm is not None and fit_output_subspace:
            self._set_output_subspace(config.generator.output_subspace_tolerance_mm)
        self.D = Discriminator(uv=data.uv, triangles=data.triangles, reference=data.reference,
                               n_classes=self.n_classes, config=config.discriminator)
        self.reg = LaplacianRegularizer(positions=data.reference, triangles=data.triangles,
                                        unit_mm=config.loss.laplacian_unit_mm,
                                        weighting=config.loss.laplacian_weighting)
        for net in (self.G, self.D, self.reg):
            net.to(self.device)
        self.opt_g = torch.optim.Adam(self.G.parameters(), lr=oc.lr, betas=oc.betas, foreach=True)
        self.opt_d = torch.optim.Adam(self.D.parameters(), lr=oc.lr, betas=oc.betas, foreach=True)
        dims = self.G.factor_dims
        # T^f: one code per label, sampled once and kept (thesis §5.3.3)
        self.fixed_codes = {f: torch.randn(len(names[f]), dims[f], generator=self.gen) for f in LABELLED_FACTORS}
        self.class_weights = {f: torch.as_tensor(king_zeng_weights(data.labels.counts(f)), dtype=torch.float32,
                                                 device=self.device) for f in self.heads}
        self.train_index = np.asarray(data.labels.train_index)
        # the same-identity pair critic (lambda_pair > 0), initialised after everything above
        self.pair_critic: PairCritic | None = None
        self.opt_p: torch.optim.Optimizer | None = None
        dc = config.discriminator
        if self.loss_cfg.lambda_pair > 0:
            self.pair_critic = PairCritic(image_size=dc.image_size, channels=dc.pair_channels,
                                          leaky_slope=dc.leaky_slope).to(self.device)
            self.opt_p = torch.optim.Adam(self.pair_critic.parameters(), lr=oc.lr, betas=oc.betas, foreach=True)
        self.step = 0
        self.elapsed_s = 0.0

    def _set_output_subspace(self, tolerance_mm: float) -> None:
        """The generator's output subspace (``gan/output_subspace.py``): the train split's faces, the rank chosen on
        the val split's (deterministic, no random draws). A resume takes the checkpoint's buffers instead (``load``)."""
        from .output_subspace import OutputSubspaceConfig, fit_output_subspace

        t0 = time.time()
        split = np.asarray(self.data.labels.split).astype(str)
        va = np.nonzero(split == "val")[0]
        tr = np.sort(np.asarray(self.data.labels.train_index))
        sub = fit_output_subspace(np.asarray(self.data.vertices[tr], np.float32),
                                  np.asarray(self.data.vertices[va], np.float32),
                                  config=OutputSubspaceConfig(tolerance_mm=float(tolerance_mm)))
        self.G.set_output_subspace(mean=sub.mean, basis=sub.basis)
        self.output_subspace_fit = {"rank": sub.rank, "val_rms_mm": sub.val_rms_mm, "train_rms_mm": sub.train_rms_mm,
                                    "training_faces": sub.training_faces, "validation_faces": sub.validation_faces,
                                    "seconds": round(time.time() - t0, 1)}

    # ------------------------------------------------------------------ sampling
    def sample_codes(self, *, phase: str, batch: int) -> tuple[dict[str, torch.Tensor], torch.Tensor, dict[str, torch.Tensor]]:
        """Codes of one batch for labelled factor ``phase``: (codes, class labels, {g: pair mask})."""
        dims = self.G.factor_dims
        g = self.gen
        cls = torch.randint(0, self.fixed_codes[phase].shape[0], (batch,), generator=g)
        codes = {f: torch.randn(batch, d, generator=g) for f, d in dims.items()}
        codes[phase] = self.fixed_codes[phase][cls]
        others = [f for f in self.heads if f != phase]
        pair_masks: dict[str, torch.Tensor] = {}
        if others:
            npairs = batch // 2
            which = torch.arange(npairs) % len(others)
            for k, f in enumerate(others):
                m = which == k
                shared = torch.randn(npairs, dims[f], generator=g)
                pairs = codes[f][: 2 * npairs].reshape(npairs, 2, dims[f])
                pairs[m] = shared[m][:, None, :].expand(-1, 2, -1)
                codes[f][: 2 * npairs] = pairs.reshape(2 * npairs, dims[f])
                pm = torch.zeros(batch, dtype=torch.bool)
                pm[: 2 * npairs] = m.repeat_interleave(2)
                pair_masks[f] = pm
        return self._on_device(codes), cls.to(self.device), self._on_device(pair_masks)

    def _on_device(self, tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """``tensors`` (drawn on the CPU) on the training device (a no-op on the CPU)."""
        return {k: v.to(self.device) for k, v in tensors.items()}

    def pair_codes(self, pairs: int) -> dict[str, torch.Tensor]:
        """Prior codes of ``pairs`` generated pairs (rows 2k, 2k+1) sharing z_id, all else independent."""
        codes = {f: torch.randn(2 * pairs, d, generator=self.gen) for f, d in self.G.factor_dims.items()}
        codes["identity"] = codes["identity"][0::2].repeat_interleave(2, dim=0)
        return self._on_device(codes)

    def real_pairs(self, pairs: int) -> torch.Tensor:
        """(2 pairs, n_v, 3) real train samples in pairs (rows 2k, 2k+1) of one identity."""
        idx = same_identity_pairs(identity=self.data.labels.identity, train_index=self.train_index, pairs=pairs,
                                  generator=self.gen)
        return self._real_faces(idx)

    def _real_faces(self, idx: np.ndarray) -> torch.Tensor:
        """(len(idx), n_v, 3) float32 corpus faces ``idx`` (mm) on the training device."""
        return torch.from_numpy(np.ascontiguousarray(self.data.vertices[idx], dtype=np.float32)).to(self.device)

    def pair_images(self, faces: torch.Tensor, *, sigma: float) -> torch.Tensor:
        """Faces in pairs (2P, n_v, 3) -> the pair critic's input (P, 6, n, n), with instance noise."""
        return pair_input(self.D.image(faces, noise=sigma, generator=self.gen))

    def pair_critic_step(self, *, sigma: float) -> dict[str, float]:
        """One WGAN-GP update of the pair critic on ``pair_count`` real and as many generated pairs."""
        net, opt, n = self.pair_critic, self.opt_p, self.loss_cfg.pair_count
        with torch.no_grad():
            x_fake = self.G(**self.pair_codes(n))
        with self._autocast():
            real = self.pair_images(self.real_pairs(n), sigma=sigma)
            fake = self.pair_images(x_fake, sigma=sigma)
            k = real.shape[0]
            s = net(torch.cat([real, fake])).float()
            w = critic_wasserstein(s[:k], s[k:])
            gp = gradient_penalty(net, real, fake, generator=self.gen)
        loss = w + self.loss_cfg.gp_weight * gp
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return {f"{PAIR_LOG_TAG}_wasserstein": float(-w.detach()), f"{PAIR_LOG_TAG}_gp": float(gp.detach())}

    def real_batch(self, batch: int) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        pos = torch.randint(0, len(self.train_index), (batch,), generator=self.gen).numpy()
        idx = np.sort(self.train_index[pos])
        labels = {f: torch.from_numpy(self.data.labels.of(f)[idx]).to(self.device) for f in self.heads}
        return self._real_faces(idx), labels

    def _autocast(self):
        if self.config.optim.bf16_autocast:
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    # ------------------------------------------------------------------ one step
    def phase(self) -> str:
        return self.heads[self.step % len(self.heads)]

    def train_step(self) -> dict[str, float]:
        cfg, lc = self.config, self.loss_cfg
        b = cfg.optim.batch_size
        sigma = cfg.discriminator.instance_noise
        phase = self.phase()
        log: dict[str, float] = {}
        critic_real = lambda img: self.D.critic(img, heads=("real",))[0]["real"]  # noqa: E731
        for _ in range(cfg.optim.d_steps_per_g_step):
            x_real, labels = self.real_batch(b)
            codes, _, _ = self.sample_codes(phase=phase, batch=b)
            with torch.no_grad():
                x_fake = self.G(**codes)
            with self._autocast():
                img_r = self.D.image(x_real, noise=sigma, generator=self.gen)
                img_f = self.D.image(x_fake, noise=sigma, generator=self.gen)
                # one trunk pass over real + fake; class heads on the real half only
                h = self.D.critic.trunk(torch.cat([img_r, img_f]))
                score = self.D.critic.head("real", h)
                out_r = {f: self.D.critic.head(f, h[:b]) for f in self.heads}
                w = critic_wasserstein(score[:b].float(), score[b:].float())
                k = lc.gp_samples or b
                gp = gradient_penalty(critic_real, img_r[:k], img_f[:k], generator=self.gen)
                cls = {f: weighted_cross_entropy(out_r[f], labels[f], class_weights=self.class_weights[f])
                       for f in self.heads}
            loss_d = w + lc.gp_weight * gp + lc.lambda_c * sum(cls.values())
            self.opt_d.zero_grad(set_to_none=True)
            loss_d.backward()
            self.opt_d.step()
            if self.pair_critic is not None:
                log.update(self.pair_critic_step(sigma=sigma))
        log.update(loss_d=float(loss_d.detach()), wasserstein=float(-w.detach()), gp=float(gp.detach()))
        for f in self.heads:
            log[f"cls_real_{f}"] = float(cls[f].detach())
            m = labels[f] >= 0
            if bool(m.any()):
                log[f"acc_real_{f}"] = float((out_r[f][m].argmax(1) == labels[f][m]).float().mean())
        # generator
        codes, cls_lab, pair_masks = self.sample_codes(phase=phase, batch=b)
        frozen = list(self.D.parameters()) + (list(self.pair_critic.parameters()) if self.pair_critic else [])
        for p in frozen:
            p.requires_grad_(False)
        terms, g_log = self.generator_terms(phase=phase, codes=codes, cls_lab=cls_lab, pair_masks=pair_masks,
                                            sigma=sigma)
        loss_g = sum(terms.values())
        self.opt_g.zero_grad(set_to_none=True)
        loss_g.backward()
        self.opt_g.step()
        for p in frozen:
            p.requires_grad_(True)
        log.update(phase=phase, loss_g=float(loss_g.detach()), **g_log)
        self.step += 1
        return log

    def generator_terms(self, *, phase: str, codes: dict[str, torch.Tensor], cls_lab: torch.Tensor,
                        pair_masks: dict[str, torch.Tensor], sigma: float
                        ) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """The generator loss of one batch (eq. 5.8 plus the pair critic) as its weighted terms, whose
        sum is the loss the step minimises, and the raw values for the log.

        Terms (each already multiplied by its weight): ``adversarial`` (lambda_1), ``classification``
        (lambda_2), ``laplacian`` (lambda_4), one ``feature_<g>`` per factor g with pairs in the batch
        (lambda_3; absent when lambda_3 = 0) and ``side_pair`` (lambda_pair; with the pair critic). Random
        draws (instance noise, the pair critic's codes) come from ``self.gen`` in a fixed order, so a step
        is reproducible.
        """
        lc = self.loss_cfg
        d = self.G.displacements(**codes)
        x = self.G.reference + d
        with self._autocast():
            img = self.D.image(x, noise=sigma, generator=self.gen)
            out, feats = self.D.critic(img)
            adv = generator_adversarial(out["real"].float())
            cl = weighted_cross_entropy(out[phase], cls_lab)
            feat = {f: feature_loss(feats[f][m]) for f, m in pair_masks.items() if bool(m.any())}
        lap = self.reg(d) if lc.lambda_4 > 0 else self.reg(d.detach())
        terms: dict[str, torch.Tensor] = {"adversarial": lc.lambda_1 * adv, "classification": lc.lambda_2 * cl,
                                          "laplacian": lc.lambda_4 * lap}
        if lc.lambda_3 > 0:
            terms.update({f"feature_{f}": lc.lambda_3 * v for f, v in feat.items()})
        log: dict[str, float] = {}
        if self.pair_critic is not None:
            with self._autocast():
                adv_pair = generator_adversarial(self.pair_critic(self.pair_images(
                    self.G(**self.pair_codes(lc.pair_count)), sigma=sigma)).float())
            terms[f"side_{PAIR_LOG_TAG}"] = lc.lambda_pair * adv_pair
            log[f"adv_{PAIR_LOG_TAG}"] = float(adv_pair.detach())
        log.update(adv=float(adv.detach()), cls_fake=float(cl.detach()), lap=float(lap.detach()),
                   acc_fake=float((out[phase].argmax(1) == cls_lab).float().mean()),
                   disp_rms_mm=float(d.detach().pow(2).sum(-1).mean().sqrt()))
        log.update({f"feat_{f}": float(v.detach()) for f, v in feat.items()})
        return terms, log

    # ------------------------------------------------------------------ evaluation
    @torch.no_grad()
    def evaluate(self, *, max_per_split: int = 600, fake_per_class: int = 8) -> dict[str, float]:
        """Critic classification accuracy on real train / val+test samples and on G(T^f_c)."""
        res: dict[str, float] = {}
        lab = self.data.labels
        rng = np.random.default_rng(1234)
        for f in self.heads:
            arr = lab.of(f)
            for split_name, sel in (("train", lab.split == "train"), ("heldout", lab.split != "train")):
                idx = np.nonzero(sel & (arr >= 0))[0]
                if idx.size == 0:
                    continue
                if idx.size > max_per_split:
                    idx = np.sort(rng.choice(idx, size=max_per_split, replace=False))
                correct = 0
                for s in range(0, idx.size, 256):
                    ii = idx[s:s + 256]
                    out, _ = self.D.critic(self.D.image(self._real_faces(ii)), heads=(f,))
                    correct += int((out[f].argmax(1).cpu().numpy() == arr[ii]).sum())
                res[f"acc_real_{split_name}_{f}"] = correct / idx.size
            k = self.fixed_codes[f].shape[0]
            g = torch.Generator().manual_seed(99)
            cls = torch.arange(k).repeat_interleave(fake_per_class)
            correct = 0
            for s in range(0, cls.numel(), 256):
                c = cls[s:s + 256]
                codes = {ff: torch.randn(c.numel(), dd, generator=g) for ff, dd in self.G.factor_dims.items()}
                codes[f] = self.fixed_codes[f][c]
                out, _ = self.D.critic(self.D.image(self.G(**self._on_device(codes))), heads=(f,))
                correct += int((out[f].argmax(1).cpu() == c).sum())
            res[f"acc_fake_{f}"] = correct / cls.numel()
        return res

    # ------------------------------------------------------------------ state
    def meta(self) -> GanMeta:
        return GanMeta(config=self.config, step=self.step, label_names=dict(self.data.labels.names),
                       fixed_codes={f: v.numpy().copy() for f, v in self.fixed_codes.items()},
                       ablation=self.config.ablation, corpus_cache_key=self.data.corpus_cache_key)

    def save(self, path: Path | str) -> Path:
        state = {"opt_g": self.opt_g.state_dict(), "opt_d": self.opt_d.state_dict(),
                 "rng": self.gen.get_state(), "step": self.step, "elapsed_s": self.elapsed_s}
        if self.pair_critic is not None:
            key, okey = PAIR_STATE_KEYS
            state.update({key: self.pair_critic.state_dict(), okey: self.opt_p.state_dict()})
        return save_checkpoint(path, meta=self.meta(), generator=self.G, discriminator=self.D, state=_on_cpu(state))

    def load(self, path: Path | str, *, fork: bool = False) -> GanMeta:
        """Continue the training state of checkpoint ``path`` (returns its meta). ``fork=True``: ``path`` is
        another run's checkpoint and this run's config may drop parts of it (``gan/fork.py``)."""
        payload, meta = load_checkpoint(path)
        if "state" not in payload or "discriminator" not in payload:
            raise ValueError(f"{path} holds a generator only (an averaged or exported one, no critic or optimiser "
                             "state): it cannot be resumed or forked")
        sd = dict(payload["generator"])
        tolerance = self.config.generator.output_subspace_tolerance_mm
        if "output_basis" in sd:
            if tolerance is None:
                raise ValueError(f"{path} was trained with an output subspace; resume it with one")
            self.G.set_output_subspace(mean=sd["output_mean"], basis=sd["output_basis"])
        elif tolerance is not None:
            # a plain checkpoint resumed with an output subspace (a fork): the projection starts here
            if not self.G.has_output_subspace:
                self._set_output_subspace(tolerance)
            sd.update(output_mean=self.G.output_mean, output_basis=self.G.output_basis)
        self.G.load_state_dict(sd)
        st = payload["state"]
        d_state, d_opt = payload["discriminator"], st["opt_d"]
        if fork:
            d_state, d_opt = fork_critic_state(source_state=d_state, source_optimizer=d_opt, critic=self.D)
        self.D.load_state_dict(d_state)
        self.opt_g.load_state_dict(st["opt_g"])
        self.opt_d.load_state_dict(d_opt)
        if self.pair_critic is not None:
            key, okey = PAIR_STATE_KEYS
            if key not in st:
                raise ValueError(f"{path} has no identity pair critic state ({key}) but the config asks for one")
            self.pair_critic.load_state_dict(st[key])
            self.opt_p.load_state_dict(st[okey])
        self.gen.set_state(st["rng"])
        self.step = int(st["step"])
        self.elapsed_s = float(st["elapsed_s"])
        self.fixed_codes = {f: torch.as_tensor(v) for f, v in meta.fixed_codes.items()}
        return meta


def _on_cpu(tree):
    """``tree`` (dicts, lists, tuples of tensors and plain values) with every tensor on the CPU, so a
    checkpoint written by a run on a GPU holds no device tensors (``Optimizer.load_state_dict`` moves the
    moments back to the parameters' device on load)."""
    if isinstance(tree, torch.Tensor):
        return tree.detach().cpu()
    if isinstance(tree, dict):
        return {k: _on_cpu(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return type(tree)(_on_cpu(v) for v in tree)
    return tree


# ---------------------------------------------------------------------- CLI
def _log_line(fh, obj: dict) -> None:
    fh.write(json.dumps(obj) + "\n")
    fh.flush()


def append_history(run_dir: Path, record: dict) -> None:
    """Append one record to the run's training history ``run_dir/history.jsonl`` (one JSON object per line).
    ``run`` writes a ``"start"`` record each time it starts or resumes: the step it starts from, the settings
    it trains with from there (``config``), threads, and whether the output subspace was fitted at this start
    (a fork of a plain checkpoint). A checkpoint copied in from another run is a fork too: a record of kind
    ``"origin"`` (``step``, ``note``) says where it came from. The model card shows the history
    (``export.model_card``)."""
    with open(history_path(run_dir), "a") as fh:
        fh.write(json.dumps(record) + "\n")


def _target_steps(run_dir: Path, default: int) -> int:
    """The step target: ``run_dir/target_steps`` (one integer, may be edited while the run is going)
    overrides ``default`` (``--steps``)."""
    f = run_dir / "target_steps"
    try:
        return int(f.read_text().strip())
    except (OSError, ValueError):
        return default


def run(*, run_dir: Path, config: GanConfig, resume: bool, data: TrainData | None = None,
        fork_from: Path | None = None, device: str = "cpu", stop_at: float | None = None,
        out=sys.stdout) -> Trainer:
    """Train (or resume) a run until ``config.optim.steps`` steps are done. ``fork_from``: a new run that
    continues another run's checkpoint under ``config`` (``gan/fork.py``); its history starts with the
    source run's records up to the fork, then an ``"origin"`` record. ``device``: where the networks train
    (``"cpu"``, ``"cuda"``); a run can be resumed on another device. ``stop_at``: a wall-clock time
    (``time.time()``) after which no further step starts; the run then stops and saves its checkpoint as on
    SIGTERM, and a resume continues it (the returned trainer's ``step`` says how far it got)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    ck = checkpoint_path(run_dir)
    if ck.exists() and not resume:
        raise SystemExit(f"{ck} exists: pass --resume to continue, or use another --run")
    if fork_from is not None and ck.exists():
        raise SystemExit(f"{ck} exists: a fork starts a new run; resume this one with --resume alone")
    torch.set_num_threads(config.optim.threads)
    t0 = time.time()
    if data is None:
        data = load_training_data(config=config)
    resumed = resume and ck.exists()
    tr = Trainer(config=config, data=data, fit_output_subspace=not resumed and fork_from is None, device=device)
    if resumed:
        tr.load(ck)
        print(f"[gan] resumed {ck} at step {tr.step}", file=out, flush=True)
    if fork_from is not None:
        source = checkpoint_path(fork_from)
        source_meta = tr.load(source, fork=True)
        for r in run_history(source, step=tr.step):
            append_history(run_dir, {**r, "note": f"(source run {run_dir_of(source)}) {r.get('note', '')}".strip()})
        append_history(run_dir, {"kind": "origin", "step": tr.step, "source": str(source),
                                 "source_config": gan_config_to_dict(source_meta.config),
                                 "note": f"forked from {source} (step {tr.step}, ablation {source_meta.ablation}) "
                                         f"by gan.train --fork-from; ablation here {config.ablation}"})
        print(f"[gan] forked {source} at step {tr.step}", file=out, flush=True)
    append_history(run_dir, {"kind": "start", "step": tr.step, "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                             "resumed": bool(resumed or fork_from is not None), "threads": config.optim.threads,
                             "device": str(tr.device),
                             "output_subspace": (None if not tr.G.has_output_subspace else
                                                 {"rank": int(tr.G.output_basis.shape[1]),
                                                  "fitted_here": tr.output_subspace_fit is not None}),
                             "config": gan_config_to_dict(config)})
    (run_dir / "config.json").write_text(json.dumps(gan_config_to_dict(config), indent=1))
    print(f"[gan] setup {time.time() - t0:.1f} s; heads {tr.n_classes}; ablation {config.ablation}; "
          f"loss {dataclasses.asdict(tr.loss_cfg)}", file=out, flush=True)
    if tr.output_subspace_fit is not None:
        print(f"[gan] output subspace {tr.output_subspace_fit}", file=out, flush=True)
    oc = config.optim
    last_ck = time.time()
    stop = {"flag": False}

    def _term(signum, frame):  # noqa: ARG001
        stop["flag"] = True

    old = signal.signal(signal.SIGTERM, _term)
    target = oc.steps
    with open(run_dir / "metrics.jsonl", "a") as mf:
        while tr.step < target and not stop["flag"]:
            target = _target_steps(run_dir, oc.steps)
            if tr.step >= target:
                break
            if stop_at is not None and time.time() >= stop_at:
                print(f"[gan] time budget reached at step {tr.step}; stopping with a checkpoint", file=out, flush=True)
                break
            ts = time.time()
            log = tr.train_step()
            dt = time.time() - ts
            tr.elapsed_s += dt
            if tr.step % oc.log_every == 0 or tr.step == 1:
                _log_line(mf, {"kind": "train", "step": tr.step, "step_s": round(dt, 4),
                               "elapsed_s": round(tr.elapsed_s, 1), **log})
                print(f"[gan] step {tr.step} {dt:.2f}s/step D {log['loss_d']:.3f} W {log['wasserstein']:.3f} "
                      f"gp {log['gp']:.3f} G {log['loss_g']:.3f} adv {log['adv']:.3f} cls_fake({log['phase']}) "
                      f"{log['cls_fake']:.3f} acc_fake {log['acc_fake']:.2f} lap {log['lap']:.4f} "
                      f"disp {log['disp_rms_mm']:.2f}mm", file=out, flush=True)
            if tr.step % oc.eval_every == 0 or tr.step == target:
                ev = tr.evaluate()
                _log_line(mf, {"kind": "eval", "step": tr.step, **ev})
                print(f"[gan] eval step {tr.step}: " + " ".join(f"{k} {v:.3f}" for k, v in ev.items()),
                      file=out, flush=True)
            if tr.step in oc.keep_steps:
                tr.save(run_dir / f"checkpoint_step{tr.step}.pt")
            if time.time() - last_ck >= oc.checkpoint_every_s or tr.step == target:
                tr.save(run_dir)
                last_ck = time.time()
    signal.signal(signal.SIGTERM, old)
    if not ck.exists() or checkpoint_meta(ck).step != tr.step:
        tr.save(run_dir)
    print(f"[gan] done: {tr.step} steps, {tr.elapsed_s:.0f} s of steps", file=out, flush=True)
    return tr


def _cli_type(parse):
    """An argparse ``type`` from a parser that raises ``ValueError``: argparse shows the parser's message
    (it hides a plain ValueError's behind "invalid value")."""
    def convert(text: str):
        try:
            return parse(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    convert.__name__ = parse.__name__
    return convert


def training_device_arg(text: str) -> str:
    """argparse ``type`` of ``--device``: a torch device this torch can train on (``cpu``, ``cuda``, ``cuda:1``),
    as its canonical name; anything else is a usage error with the reason."""
    try:
        device = torch.device(text)
    except RuntimeError as e:
        raise argparse.ArgumentTypeError(f"{text!r} is not a torch device ({e})") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise argparse.ArgumentTypeError(f"{text}: this torch sees no CUDA device")
    if device.type not in ("cpu", "cuda"):
        raise argparse.ArgumentTypeError(f"{text}: gan.train runs on cpu or cuda only")
    return str(device)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, type=Path, help="run directory (checkpoints, metrics)")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--fork-from", type=Path, default=None,
                    help="start this new run from another run's checkpoint (file or run directory), with its "
                         "settings and random state, changed by the options given here (e.g. --ablation; gan/fork.py)")
    ap.add_argument("--steps", type=int, default=None, help="total generator steps (default: config)")
    ap.add_argument("--ablation", default="none",
                    choices=["none", "no_feature_loss", "no_laplacian", "no_expression_classifier"])
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--device", default="cpu", type=training_device_arg,
                    help="where the networks train: cpu (default) or cuda[:N]; the random draws stay on the CPU, "
                         "so a run resumes on either device (gan/random_draws.py)")
    ap.add_argument("--keep-steps", default="", help="comma-separated steps at which to keep a checkpoint copy")
    ap.add_argument("--bf16", action="store_true", help="bf16 autocast of the critic (on the training device)")
    ap.add_argument("--lambda-3", type=float, default=None, help="feature-loss weight (default: config, thesis 0.5)")
    ap.add_argument("--lambda-pair", type=float, default=None,
                    help="weight of the same-identity pair critic (gan/pair_critic.py; default: config, 0 = off)")
    ap.add_argument("--factor-dims", type=_cli_type(parse_factor_dims), default=None,
                    help="latent widths, e.g. identity=50,expression=50,viseme=50,noise=5 (thesis §5.4.6; "
                         "default: config, 65/20/10/5); a new run only")
    ap.add_argument("--output-subspace-tolerance", type=float, default=None,
                    help="project G's faces during training onto the training faces' principal subspace of the "
                         "smallest rank that reconstructs the val faces to this rms in mm (gan/output_subspace.py; "
                         "default: config, off); may be added when resuming a plain run (a fork)")
    a = ap.parse_args(argv)
    cfg = GanConfig(ablation=a.ablation)
    ck = checkpoint_path(a.run)
    if a.fork_from is not None and a.resume:
        ap.error("--fork-from starts a new run: resume it later with --resume alone")
    if a.resume and ck.exists():
        cfg = dataclasses.replace(checkpoint_meta(ck).config, ablation=a.ablation)
    if a.fork_from is not None:
        if not checkpoint_path(a.fork_from).is_file():
            ap.error(f"--fork-from: no checkpoint {checkpoint_path(a.fork_from)}")
        cfg = dataclasses.replace(checkpoint_meta(a.fork_from).config, ablation=a.ablation)
    o = cfg.optim
    o = dataclasses.replace(o, steps=a.steps if a.steps is not None else o.steps,
                            threads=a.threads if a.threads is not None else o.threads,
                            keep_steps=tuple(int(s) for s in a.keep_steps.split(",") if s) or o.keep_steps,
                            bf16_autocast=a.bf16 or o.bf16_autocast)
    cfg = dataclasses.replace(cfg, optim=o)
    if a.lambda_3 is not None:
        cfg = dataclasses.replace(cfg, loss=dataclasses.replace(cfg.loss, lambda_3=a.lambda_3))
    if a.lambda_pair is not None:
        cfg = dataclasses.replace(cfg, loss=dataclasses.replace(cfg.loss, lambda_pair=a.lambda_pair))
    if a.factor_dims is not None and a.factor_dims != cfg.generator.factor_dims:
        if (a.resume and ck.exists()) or a.fork_from is not None:
            ap.error(f"--factor-dims: {a.run} was trained with {dict(cfg.generator.factor_dims)}; "
                     "the latent widths of a run cannot change on resume or fork")
        cfg = dataclasses.replace(cfg, generator=dataclasses.replace(cfg.generator, factor_dims=a.factor_dims))
    if a.output_subspace_tolerance is not None:
        if not a.output_subspace_tolerance > 0:
            ap.error("--output-subspace-tolerance must be > 0")
        cfg = dataclasses.replace(cfg, generator=dataclasses.replace(
            cfg.generator, output_subspace_tolerance_mm=a.output_subspace_tolerance))
    run(run_dir=a.run, config=cfg, resume=a.resume, fork_from=a.fork_from, device=a.device)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
