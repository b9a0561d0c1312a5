"""Training of the cross-modal face-normal network (thesis §6.2.3), resumable.

Objective: minimise the masked cosine loss (eq. 6.1) of the image→normal and normal→normal passes
and the masked L2 loss (eq. 6.2) of the image→image pass, plus a binary cross-entropy on the
face-mask logit. Every mini-batch holds one kind of data, as in the thesis:

* a **paired** batch (real Yale B pairs or synthetic renders) runs a normal→normal iteration, then
  an image→normal + image→image iteration (losses summed with equal weights);
* a **normals-only** batch (synthetic normal maps whose images are never shown) runs a
  normal→normal iteration.

``variant`` chooses the run of the ablation: ``cross_modal`` (the method; with the network's
``skip_mode``) or ``image_to_normal`` (the E_I→D_N branch alone, trained on pairs only).

Adam (thesis: learning rate 1e-4), bf16 autocast and channels-last on the CPU, a checkpoint every
``checkpoint_every`` steps in ``run_dir`` (model, optimiser, step, sampler state): rerunning the
same command resumes. ``run_dir/final.pt`` holds the finished weights and the configs.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from ..report_files import TRAINING_ROOT
from .network import CrossModalNet, NetworkConfig
from .synthetic_cache import PairArrays, SyntheticSetConfig, build_synthetic_set, load_synthetic_set

__all__ = ["TrainConfig", "cosine_loss", "train", "load_trained", "VARIANTS"]

VARIANTS = ("cross_modal", "image_to_normal")


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    network: NetworkConfig = field(default_factory=NetworkConfig)
    variant: str = "cross_modal"
    steps: int = 3000
    batch: int = 12
    learning_rate: float = 2e-4
    final_learning_rate: float = 2e-5      # cosine decay to this
    real_fraction: float = 0.5             # paired batches drawn from the real set
    normals_only_fraction: float = 0.15    # of all batches (cross_modal only)
    mask_weight: float = 0.2
    flip_probability: float = 0.5
    crop_jitter: float = 0.06              # scale/shift jitter of real crops (synthetic ones carry theirs)
    checkpoint_every: int = 100
    threads: int = 2
    bf16: bool = True
    seed: int = 0
    synthetic: SyntheticSetConfig = field(default_factory=SyntheticSetConfig)
    run_dir: Path = TRAINING_ROOT / "runs" / "normals" / "net"

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}")


def cosine_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Eq. 6.1 over the mask: 1 - mean over masked pixels of cos(pred, target). (B, 3, H, W),
    (B, 3, H, W), (B, 1, H, W) float."""
    cos = F.cosine_similarity(pred.float(), target.float(), dim=1, eps=1e-6).unsqueeze(1)
    return 1.0 - (cos * mask).sum() / mask.sum().clamp(min=1.0)


def image_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Eq. 6.2 over the mask: mean squared error of masked pixels."""
    d = ((pred.float() - target.float()) ** 2).sum(dim=1, keepdim=True)
    return (d * mask).sum() / mask.sum().clamp(min=1.0) / 3.0


def _to_tensors(arrays: PairArrays, idx: np.ndarray):
    img = torch.from_numpy(arrays.image[idx].astype(np.float32) / 255.0).permute(0, 3, 1, 2)
    nrm = torch.from_numpy(arrays.normals[idx].astype(np.float32) / 127.0).permute(0, 3, 1, 2)
    msk = torch.from_numpy(arrays.mask[idx].astype(np.float32)).unsqueeze(1)
    if img.shape[1] == 1:
        img = img.repeat(1, 3, 1, 1)
    return img, nrm, msk


def _augment(img, nrm, msk, rng: np.random.Generator, *, flip_p: float, jitter: float, photometric: bool):
    """Horizontal flips (normals' x negated), scale/shift jitter (bilinear; normals renormalised,
    masks thresholded) and, for real images, gain and gamma changes."""
    b = img.shape[0]
    flip = torch.from_numpy(rng.random(b) < flip_p)
    if flip.any():
        img[flip] = img[flip].flip(-1)
        nrm[flip] = nrm[flip].flip(-1)
        nrm[flip, 0] = -nrm[flip, 0]
        msk[flip] = msk[flip].flip(-1)
    if jitter > 0:
        s = torch.from_numpy(1 + rng.uniform(-jitter, jitter, b)).float()
        t = torch.from_numpy(rng.uniform(-jitter, jitter, (b, 2))).float()
        theta = torch.zeros(b, 2, 3)
        theta[:, 0, 0] = s
        theta[:, 1, 1] = s
        theta[:, :, 2] = t
        grid = F.affine_grid(theta, list(img.shape), align_corners=False)
        img = F.grid_sample(img, grid, mode="bilinear", padding_mode="border", align_corners=False)
        nrm = F.grid_sample(nrm, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        msk = (F.grid_sample(msk, grid, mode="bilinear", padding_mode="zeros", align_corners=False) > 0.99).float()
        nrm = nrm / torch.linalg.vector_norm(nrm, dim=1, keepdim=True).clamp(min=1e-6) * msk
    if photometric:
        gain = torch.from_numpy(rng.uniform(0.7, 1.4, (b, 1, 1, 1))).float()
        gamma = torch.from_numpy(rng.uniform(0.8, 1.25, (b, 1, 1, 1))).float()
        img = (img.clamp(0, 1) ** gamma * gain).clamp(0, 1)
    return img, nrm, msk


def _lr(cfg: TrainConfig, step: int) -> float:
    warm = 100
    if step < warm:
        return cfg.learning_rate * (step + 1) / warm
    p = (step - warm) / max(cfg.steps - warm, 1)
    return cfg.final_learning_rate + 0.5 * (cfg.learning_rate - cfg.final_learning_rate) * (1 + np.cos(np.pi * p))


def _config_json(cfg: TrainConfig) -> dict:
    return json.loads(json.dumps(asdict(cfg), default=str))


def train(cfg: TrainConfig, *, real: PairArrays | None, log_every: int = 20) -> Path:
    """Train (or resume) into ``cfg.run_dir``; returns the path of ``final.pt``."""
    torch.set_num_threads(cfg.threads)
    run = Path(cfg.run_dir)
    run.mkdir(parents=True, exist_ok=True)
    final = run / "final.pt"
    if final.exists():
        return final
    synth = load_synthetic_set(cfg.synthetic)
    torch.manual_seed(cfg.seed)
    net = CrossModalNet(cfg.network).to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.learning_rate)
    step = 0
    rng = np.random.default_rng(cfg.seed)
    ckpt = run / "checkpoint.pt"
    if ckpt.exists():
        state = torch.load(ckpt, map_location="cpu", weights_only=False)
        net.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        step = int(state["step"])
        rng.bit_generator.state = state["rng"]
        print(f"resuming {run} at step {step}")
    (run / "config.json").write_text(json.dumps(_config_json(cfg), indent=1))
    n_synth = len(synth)
    # the last tenth of the synthetic set is never shown as images: the normals-only data
    split = int(n_synth * 0.9) if cfg.variant == "cross_modal" else n_synth
    log = open(run / "log.jsonl", "a")
    net.train()
    t0 = time.time()
    ctx = (lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if cfg.bf16 else torch.enable_grad
    while step < cfg.steps:
        for g in opt.param_groups:
            g["lr"] = _lr(cfg, step)
        r = rng.random()
        losses = {}
        if cfg.variant == "cross_modal" and r < cfg.normals_only_fraction:
            idx = rng.integers(split, n_synth, cfg.batch) if split < n_synth else rng.integers(0, n_synth, cfg.batch)
            _, nrm, msk = _to_tensors(synth, idx)
            _, nrm, msk = _augment(torch.zeros_like(nrm), nrm, msk, rng, flip_p=cfg.flip_probability, jitter=0,
                                   photometric=False)
            kind = "normals"
        else:
            use_real = real is not None and rng.random() < cfg.real_fraction
            src = real if use_real else synth
            hi = len(src) if use_real else split
            idx = rng.integers(0, hi, cfg.batch)
            img, nrm, msk = _to_tensors(src, idx)
            img, nrm, msk = _augment(img, nrm, msk, rng, flip_p=cfg.flip_probability,
                                     jitter=cfg.crop_jitter if use_real else 0.0, photometric=use_real)
            kind = "real" if use_real else "synthetic"
        nrm = nrm.contiguous(memory_format=torch.channels_last)
        if cfg.variant == "cross_modal":
            opt.zero_grad(set_to_none=True)
            with ctx():
                n_hat, _ = net.normal_to_normal(nrm)
                loss = cosine_loss(n_hat, nrm, msk)
            loss.backward()
            opt.step()
            losses["n2n"] = float(loss)
        if kind != "normals":
            img = img.contiguous(memory_format=torch.channels_last)
            opt.zero_grad(set_to_none=True)
            with ctx():
                n_hat, m_logit = net.image_to_normal(img)
                loss_n = cosine_loss(n_hat, nrm, msk)
                loss_m = F.binary_cross_entropy_with_logits(m_logit.float(), msk)
                loss = loss_n + cfg.mask_weight * loss_m
                if cfg.variant == "cross_modal":
                    i_hat = net.image_to_image(img)
                    loss_i = image_loss(i_hat, img, msk)
                    loss = loss + loss_i
                    losses["i2i"] = float(loss_i)
            loss.backward()
            opt.step()
            losses["i2n"] = float(loss_n)
            losses["mask"] = float(loss_m)
        step += 1
        if step % log_every == 0 or step == cfg.steps:
            rec = {"step": step, "kind": kind, "lr": _lr(cfg, step - 1), "s": round(time.time() - t0, 1), **losses}
            log.write(json.dumps(rec) + "\n")
            log.flush()
            print(json.dumps(rec), flush=True)
        if step % cfg.checkpoint_every == 0 or step == cfg.steps:
            tmp = ckpt.with_suffix(".tmp")
            torch.save({"model": net.state_dict(), "optimizer": opt.state_dict(), "step": step,
                        "rng": rng.bit_generator.state}, tmp)
            tmp.replace(ckpt)
    torch.save({"model": net.state_dict(), "network": asdict(cfg.network), "train": _config_json(cfg)}, final)
    return final


def load_trained(path: Path) -> CrossModalNet:
    """The network of a ``final.pt`` (or ``checkpoint.pt`` with ``config.json`` beside it), in eval mode."""
    state = torch.load(path, map_location="cpu", weights_only=False)
    if "network" in state:
        net_cfg = state["network"]
    else:
        net_cfg = json.loads((Path(path).parent / "config.json").read_text())["network"]
    net_cfg = dict(net_cfg)
    net_cfg["widths"] = tuple(net_cfg["widths"])
    net = CrossModalNet(NetworkConfig(**net_cfg))
    net.load_state_dict(state["model"])
    return net.eval()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variant", choices=VARIANTS, default="cross_modal")
    ap.add_argument("--skip-mode", default="deactivable")
    ap.add_argument("--steps", type=int, default=TrainConfig.steps)
    ap.add_argument("--batch", type=int, default=TrainConfig.batch)
    ap.add_argument("--pairs", type=int, default=SyntheticSetConfig.pairs)
    ap.add_argument("--workers", type=int, default=2, help="processes rendering the synthetic set")
    ap.add_argument("--threads", type=int, default=TrainConfig.threads, help="PyTorch threads of the training")
    ap.add_argument("--run", type=Path, default=None, help="run folder (default runs/normals/<variant>_<skip mode>)")
    ap.add_argument("--build-only", action="store_true", help="only render the synthetic set")
    ap.add_argument("--no-real", action="store_true", help="train on synthetic pairs only")
    a = ap.parse_args(argv)
    synth = replace(SyntheticSetConfig(), pairs=a.pairs)
    build_synthetic_set(synth, workers=a.workers)
    if a.build_only:
        return 0
    run = a.run or TRAINING_ROOT / "runs" / "normals" / f"{a.variant}_{a.skip_mode}"
    cfg = TrainConfig(network=NetworkConfig(skip_mode=a.skip_mode), variant=a.variant, steps=a.steps,
                      batch=a.batch, threads=a.threads, synthetic=synth, run_dir=run)
    real = None
    if not a.no_real:
        from .real_pairs import yaleb_training_pairs

        real = yaleb_training_pairs(resolution=cfg.network.resolution)
    print(train(cfg, real=real))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
