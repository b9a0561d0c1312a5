"""Train the multilinear autoencoder (thesis ch. 3).

    python -m mien_training.mae.train --run training/runs/mae [--resume] [--pretrain-steps N] ...

Stage 0 (data): build the corpus and the rigs of the training identities (``corpus.rigs``),
  the decoder in closed form over the complete identity x ARKit-unit tensor
  (``mae.unit_tensor``: constant terms, identity ``d_id``, expression = the 53 ARKit
  weights, vertex rank ``rank``), and render a fixed pool of ``pool_copies`` heightmaps per
  training sample (copy 0 clean, the others augmented), cached in the run folder. Every
  training sample then has exact target codes: its identity's code and its ARKit weights.
Stage 1 (pretrain): encoder only, decoder fixed; generative loss (eq. 3.5) on the pool,
  plus ``code_weight`` x MSE of standardised codes towards the target codes.
Stage 2 (finetune): L_G + lambda L_L (eq. 3.7-3.10) with a bank of the codes of the whole
  training set; the decoder stays fixed unless ``finetune_decoder`` (the closed form is the
  least-squares optimum over the tensor, and a moved decoder loses the exact ARKit meaning of
  the expression code).
Checkpoints every ``checkpoint_every_s`` seconds and at the end of each stage; ``--resume``
continues from ``<run>/last.pt``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .. import TRAINING_ROOT
from ..config import HeightmapSpec
from .autoencoder import MultilinearAutoencoder
from .corpus_adapter import MaeData, load_mae_data
from .encoder import HeightmapEncoder
from .losses import LatentBank, generative_loss, latent_loss
from ..corpus.rigs import identity_rigs
from .multilinear_decoder import MultilinearDecoder
from .unit_tensor import UnitTensorModel, fit_unit_tensor


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    run_dir: Path = TRAINING_ROOT / "runs" / "mae"
    d_id: int = 100                   # ICT identities span 100 dimensions
    rank: int = 256
    interaction_ridge: float = 0.1    # mae.unit_tensor
    finetune_decoder: bool = False
    width: int = 32
    input_pool: int = 2
    pool_copies: int = 2
    batch_size: int = 64
    pretrain_steps: int = 3000
    finetune_steps: int = 1000
    # optional wall-clock budgets per stage (s): a stage ends at its step count or its budget,
    # whichever comes first, and the lr schedule follows max(step fraction, time fraction)
    pretrain_seconds: float | None = None
    finetune_seconds: float | None = None
    optimizer: str = "adam"          # "adam" | "adadelta"
    lr_pretrain: float = 1e-3         # adadelta: 0.01 (thesis)
    lr_finetune: float = 2e-4         # adadelta: 1.0 (thesis)
    lr_decoder_scale: float = 0.25    # decoder lr = lr_finetune * this (adam)
    code_weight: float = 10.0
    latent_lambda: float = 1.0
    bf16: bool = True
    threads: int = 2
    seed: int = 0
    checkpoint_every_s: float = 180.0
    log_every: int = 25
    heightmap: HeightmapSpec | None = None   # None: the corpus' heightmap.DEFAULT_HEIGHTMAP_SPEC
    small: bool = False               # tiny corpus (tests)
    init_state: Path | None = None    # warm start: model state dict (e.g. <run>/pretrained.pt) loaded before stage 1


def config_dict(cfg: TrainConfig) -> dict:
    def conv(v):
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, Path):
            return str(v)
        if isinstance(v, tuple):
            return list(v)
        return v
    return conv(cfg)


class Logger:
    def __init__(self, path: Path | None) -> None:
        self.f = open(path, "a") if path is not None else None

    def __call__(self, msg: str) -> None:
        line = f"[{time.strftime('%H:%M:%S')}] {msg}"
        print(line, flush=True)
        if self.f:
            self.f.write(line + "\n")
            self.f.flush()


# ------------------------------------------------------------------------------------------
@dataclass
class Prepared:
    data: MaeData
    spec: HeightmapSpec
    train_idx: np.ndarray           # corpus indices of training samples
    val_idx: np.ndarray
    pool: np.ndarray                # (n_train, copies, R, R) uint16
    val_pool: np.ndarray            # (n_val, 2, R, R) uint16: clean + augmented
    init_codes_id: np.ndarray       # (n_train, d_id) target identity codes
    init_codes_exp: np.ndarray      # (n_train, 53) target expression codes = the ARKit weights
    unit_model: UnitTensorModel


def _target_codes(data: MaeData, um: UnitTensorModel, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    row_of = {int(i): r for r, i in enumerate(um.identity_ids)}
    rows = np.array([row_of[int(data.identity[i])] for i in idx])
    return um.identity_codes[rows].astype(np.float32), np.asarray(data.expression_weights[idx], np.float32)


_POOL_DATA = None


def _pool_chunk(args):
    idx, copies, spec, seed = args
    return _POOL_DATA.render_pool(idx, copies=copies, spec=spec, seed=seed)


def render_pool_parallel(data: MaeData, idx: np.ndarray, *, copies: int, spec: HeightmapSpec, seed: int, workers: int = 2,
                         log=None) -> np.ndarray:
    """data.render_pool over ``workers`` forked processes (chunks get seeds seed*1000 + k)."""
    global _POOL_DATA
    idx = np.asarray(idx)
    if workers <= 1 or len(idx) < 64:
        return data.render_pool(idx, copies=copies, spec=spec, seed=seed, log=log)
    import multiprocessing as mp
    _POOL_DATA = data
    chunks = np.array_split(idx, workers * 4)
    with mp.get_context("fork").Pool(workers) as pool:
        parts = []
        for k, part in enumerate(pool.imap(_pool_chunk, [(c, copies, spec, seed * 1000 + k) for k, c in enumerate(chunks)])):
            parts.append(part)
            if log is not None:
                log(f"pool chunk {k + 1}/{len(chunks)}")
    _POOL_DATA = None
    return np.concatenate(parts, 0)


def prepare(cfg: TrainConfig, log: Logger) -> Prepared:
    cache = cfg.run_dir / "data_cache.npz"
    data = load_mae_data(small=cfg.small)
    spec = cfg.heightmap or data.heightmap_spec
    train_idx = np.nonzero(data.split == "train")[0]
    val_idx = np.nonzero(data.split == "val")[0]
    log(f"corpus: source={data.source} N={len(data.split)} train={len(train_idx)} val={len(val_idx)} "
        f"tensor={tuple(data.tensor.shape)}")
    t0 = time.time()
    um = unit_tensor_model(data, d_id=cfg.d_id, rank=cfg.rank, interaction_ridge=cfg.interaction_ridge)
    log(f"unit tensor {cfg.d_id}x{um.decoder.d_exp} rank {um.decoder.rank} (energy kept {um.vertex_energy_kept:.6f}):"
        f" {time.time() - t0:.1f}s")
    cid, cex = _target_codes(data, um, train_idx)
    if cache.exists():
        z = np.load(cache)
        pool, val_pool = z["pool"], z["val_pool"]
        log(f"heightmap pool from cache {pool.shape}")
    else:
        t0 = time.time()
        pool = render_pool_parallel(data, train_idx, copies=cfg.pool_copies, spec=spec, seed=cfg.seed,
                                    workers=cfg.threads, log=log)
        val_pool = render_pool_parallel(data, val_idx, copies=2, spec=spec, seed=cfg.seed + 1,
                                        workers=cfg.threads)
        cfg.run_dir.mkdir(parents=True, exist_ok=True)
        np.savez(cache, pool=pool, val_pool=val_pool)
        log(f"heightmap pool {pool.shape} rendered in {time.time() - t0:.0f}s")
    return Prepared(data=data, spec=spec, train_idx=train_idx, val_idx=val_idx, pool=pool, val_pool=val_pool,
                    init_codes_id=cid, init_codes_exp=cex, unit_model=um)


def unit_tensor_model(data: MaeData, *, d_id: int, rank: int, interaction_ridge: float) -> UnitTensorModel:
    """The closed-form decoder of the training identities' rigs (``mae.unit_tensor``)."""
    ids = np.unique(data.identity[data.split == "train"])
    rigs = identity_rigs(data.corpus, ids)
    return fit_unit_tensor(rigs, d_id=d_id, rank=rank, interaction_ridge=interaction_ridge)


def build_model(cfg: TrainConfig, prep: Prepared) -> MultilinearAutoencoder:
    dec = copy.deepcopy(prep.unit_model.decoder)
    enc = HeightmapEncoder(d_id=dec.d_id, d_exp=dec.d_exp, width=cfg.width, input_pool=cfg.input_pool)
    codes = np.concatenate([prep.init_codes_id, prep.init_codes_exp], 1)
    enc.set_code_stats(torch.as_tensor(codes.mean(0)), torch.as_tensor(codes.std(0)))
    return MultilinearAutoencoder(enc, dec)


def make_optimizer(cfg: TrainConfig, model: MultilinearAutoencoder, stage: str) -> torch.optim.Optimizer:
    if stage == "pretrain":
        groups = [{"params": list(model.encoder.parameters()), "lr": cfg.lr_pretrain}]
    else:
        groups = [{"params": list(model.encoder.parameters()), "lr": cfg.lr_finetune},
                  {"params": list(model.decoder.parameters()) if cfg.finetune_decoder else [],
                   "lr": cfg.lr_finetune * (cfg.lr_decoder_scale if cfg.optimizer == "adam" else 1.0)}]
    if cfg.optimizer == "adadelta":
        return torch.optim.Adadelta(groups)
    return torch.optim.Adam(groups)


def lr_factor(step: int, total: int, progress: float | None = None) -> float:
    """Short linear warm-up (50 steps), then cosine decay to 5 % over ``progress`` in [0, 1]
    (default: step / total)."""
    warm = min(50, max(total // 20, 1))
    if step < warm:
        return (step + 1) / warm
    p = step / max(total, 1) if progress is None else progress
    return 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(p, 1.0)))


def stage_progress(step: int, steps: int, elapsed: float, seconds: float | None) -> float:
    p = step / max(steps, 1)
    if seconds:
        p = max(p, elapsed / seconds)
    return p


def save_checkpoint(path: Path, *, model, opt, stage: str, step: int, cfg: TrainConfig, bank: LatentBank | None,
                    history: list, rng_state, stage_elapsed: float = 0.0) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save({"model": model.state_dict(), "opt": opt.state_dict() if opt is not None else None, "stage": stage,
                "step": step, "config": config_dict(cfg), "bank": None if bank is None else bank.codes,
                "history": history, "rng": rng_state, "stage_elapsed": stage_elapsed}, tmp)
    tmp.replace(path)


def load_checkpoint(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)


def heightmap_batch(pool: np.ndarray, rows: np.ndarray, copies: np.ndarray) -> torch.Tensor:
    h = torch.from_numpy(pool[rows, copies].astype(np.float32) * (1.0 / 65535.0)).unsqueeze(1)
    return h.contiguous(memory_format=torch.channels_last)


def forward_batch(model: MultilinearAutoencoder, prep: Prepared, rng: np.random.Generator, cfg: TrainConfig):
    """A random batch of pool heightmaps (rows, then copies, from ``rng``) through the model:
    (rows (B,), w_id (B, d_id), w_exp (B, d_exp) float32, generative loss L_G in mm^2)."""
    rows = rng.integers(0, len(prep.train_idx), cfg.batch_size)
    copies = rng.integers(0, prep.pool.shape[1], cfg.batch_size)
    x = heightmap_batch(prep.pool, rows, copies)
    target = torch.from_numpy(np.asarray(prep.data.vertices[prep.train_idx[rows]], np.float32))
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
        a, b = model.encoder(x)
    a, b = a.float(), b.float()
    return rows, a, b, generative_loss(model.decoder(a, b), target)


@torch.no_grad()
def encode_pool(model, pool: np.ndarray, copy: int, *, batch: int = 128, bf16: bool = True):
    model.eval()
    ids, exps = [], []
    for s in range(0, pool.shape[0], batch):
        rows = np.arange(s, min(s + batch, pool.shape[0]))
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            a, b = model.encoder(heightmap_batch(pool, rows, np.full(len(rows), copy)))
        ids.append(a.float()); exps.append(b.float())
    model.train()
    return torch.cat(ids), torch.cat(exps)


@torch.no_grad()
def validate(model, prep: Prepared, cfg: TrainConfig) -> dict:
    out = {}
    verts = torch.from_numpy(np.asarray(prep.data.vertices[prep.val_idx], np.float32))
    nr = prep.data.eval_vertices
    for copy, name in ((0, "clean"), (1, "aug")):
        a, b = encode_pool(model, prep.val_pool, copy, bf16=cfg.bf16)
        pred = model.decoder(a, b)
        err = torch.linalg.norm(pred[:, :nr] - verts[:, :nr], dim=-1)
        out[f"val_{name}_mean_mm"] = float(err.mean())
        out[f"val_{name}_median_mm"] = float(err.median())
    return out


def train(cfg: TrainConfig, *, resume: bool = False, max_seconds: float | None = None) -> Path:
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    cfg.run_dir.mkdir(parents=True, exist_ok=True)
    log = Logger(cfg.run_dir / "train.log")
    (cfg.run_dir / "config.json").write_text(json.dumps(config_dict(cfg), indent=2))
    prep = prepare(cfg, log)
    model = build_model(cfg, prep)
    model.encoder.to(memory_format=torch.channels_last)
    ckpt_path = cfg.run_dir / "last.pt"
    stage, step, history, bank_codes = "pretrain", 0, [], None
    state = None
    if cfg.init_state is not None and not (resume and ckpt_path.exists()):
        model.load_state_dict(torch.load(cfg.init_state, map_location="cpu", weights_only=False))
        log(f"warm start from {cfg.init_state}")
    if resume and ckpt_path.exists():
        state = load_checkpoint(ckpt_path)
        model.load_state_dict(state["model"])
        stage, step, history, bank_codes = state["stage"], state["step"], state["history"], state["bank"]
        log(f"resumed {stage} step {step}")
    t_start = time.time()
    rng = np.random.default_rng(cfg.seed + 1000 + step + (0 if stage == "pretrain" else 10**6))
    data = prep.data
    cstd = model.encoder.code_std.clone()
    d_id = model.decoder.d_id
    cid_t = torch.from_numpy(prep.init_codes_id)
    cex_t = torch.from_numpy(prep.init_codes_exp)
    timed_out = False

    def progress(steps: int, seconds: float | None, elapsed0: float, t_stage: float) -> float | None:
        """Progress of the running stage in [0, 1) (``lr_factor``), or None when it is over;
        sets ``timed_out`` when this invocation's ``max_seconds`` ran out first."""
        nonlocal timed_out
        prog = stage_progress(step, steps, elapsed0 + time.time() - t_stage, seconds)
        if prog >= 1.0:
            return None
        if max_seconds is not None and time.time() - t_start > max_seconds:
            timed_out = True
            return None
        return prog

    def end_stage(stage_name: str) -> None:
        """Validation errors at the end of a stage, into the history and the log."""
        v = validate(model, prep, cfg)
        history.append({"stage": f"{stage_name}_end", **v})
        log(f"{stage_name} done: {v}")

    def after_step(stage_name: str, losses: dict, *, opt, bank, elapsed0: float, t_stage: float, last_ck: float) -> float:
        """Log every ``log_every`` steps, checkpoint every ``checkpoint_every_s``; the time of the last checkpoint."""
        if step % cfg.log_every == 0:
            rec = {"stage": stage_name, "step": step, **{k: float(v) for k, v in losses.items()},
                   "rms_mm": float(losses["L_G"].sqrt()), "t": round(time.time() - t_start, 1)}
            history.append(rec)
            log(json.dumps(rec))
        if time.time() - last_ck > cfg.checkpoint_every_s:
            save_checkpoint(ckpt_path, model=model, opt=opt, stage=stage_name, step=step, cfg=cfg, bank=bank,
                            history=history, rng_state=None, stage_elapsed=elapsed0 + time.time() - t_stage)
            return time.time()
        return last_ck

    # ---------------- stage 1: pretrain the encoder, decoder fixed ----------------
    if stage == "pretrain":
        model.decoder.requires_grad_(False)
        opt = make_optimizer(cfg, model, "pretrain")
        if state is not None and state["stage"] == "pretrain" and state["opt"] is not None:
            opt.load_state_dict(state["opt"])
        last_ck = time.time()
        model.train()
        elapsed0 = state.get("stage_elapsed", 0.0) if state is not None and state["stage"] == "pretrain" else 0.0
        t_stage = time.time()
        while (prog := progress(cfg.pretrain_steps, cfg.pretrain_seconds, elapsed0, t_stage)) is not None:
            for g in opt.param_groups:
                g["lr"] = cfg.lr_pretrain * lr_factor(step, cfg.pretrain_steps, prog)
            rows, a, b, lg = forward_batch(model, prep, rng, cfg)
            if cfg.code_weight > 0:                 # every sample has exact target codes
                za = (a - cid_t[rows]) / cstd[:d_id]
                zb = (b - cex_t[rows]) / cstd[d_id:]
                lc = torch.cat([za, zb], 1).pow(2).mean()
            else:
                lc = lg * 0
            loss = lg + cfg.code_weight * lc
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            last_ck = after_step("pretrain", {"L_G": lg, "L_code": lc}, opt=opt, bank=None, elapsed0=elapsed0,
                                 t_stage=t_stage, last_ck=last_ck)
        if not timed_out:
            end_stage("pretrain")
            torch.save(model.state_dict(), cfg.run_dir / "pretrained.pt")
            stage, step = "finetune", 0
            state = None
            save_checkpoint(ckpt_path, model=model, opt=None, stage=stage, step=0, cfg=cfg, bank=None,
                            history=history, rng_state=None)

    # ---------------- stage 2: finetune encoder + decoder, L_G + lambda L_L ----------------
    if stage == "finetune" and not timed_out:
        model.decoder.requires_grad_(cfg.finetune_decoder)
        opt = make_optimizer(cfg, model, "finetune")
        if state is not None and state["stage"] == "finetune" and state["opt"] is not None:
            opt.load_state_dict(state["opt"])
        labels = {"identity": torch.as_tensor(data.identity_label[prep.train_idx]),
                  "expression": torch.as_tensor(data.expression[prep.train_idx])}
        bank = LatentBank(labels=labels, dims={"identity": model.decoder.d_id, "expression": model.decoder.d_exp})
        if bank_codes is not None:
            bank.codes = bank_codes
        else:
            a, b = encode_pool(model, prep.pool, 0, bf16=cfg.bf16)
            bank.codes = {"identity": a.clone(), "expression": b.clone()}
            log("latent bank initialised from clean heightmaps")
        last_ck = time.time()
        model.train()
        elapsed0 = state.get("stage_elapsed", 0.0) if state is not None and state["stage"] == "finetune" else 0.0
        t_stage = time.time()
        while (prog := progress(cfg.finetune_steps, cfg.finetune_seconds, elapsed0, t_stage)) is not None:
            f = lr_factor(step, cfg.finetune_steps, prog)
            opt.param_groups[0]["lr"] = cfg.lr_finetune * f
            opt.param_groups[1]["lr"] = cfg.lr_finetune * f * (cfg.lr_decoder_scale if cfg.optimizer == "adam" else 1.0)
            rows, a, b, lg = forward_batch(model, prep, rng, cfg)
            bl = {"identity": labels["identity"][rows], "expression": labels["expression"][rows]}
            stats = {m: bank.group_stats(m) for m in ("identity", "expression")}
            ll, ll_val = latent_loss({"identity": a, "expression": b}, bl, group_stats=stats)
            loss = lg + cfg.latent_lambda * ll
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            rt = torch.as_tensor(rows)
            bank.update("identity", rt, a)
            bank.update("expression", rt, b)
            step += 1
            last_ck = after_step("finetune", {"L_G": lg, "L_L": ll_val}, opt=opt, bank=bank, elapsed0=elapsed0,
                                 t_stage=t_stage, last_ck=last_ck)
        if not timed_out:
            end_stage("finetune")
            stage = "done"
        save_checkpoint(ckpt_path, model=model, opt=opt, stage=stage, step=step, cfg=cfg, bank=bank,
                        history=history, rng_state=None, stage_elapsed=elapsed0 + time.time() - t_stage)
    elif timed_out:
        save_checkpoint(ckpt_path, model=model, opt=opt, stage=stage, step=step, cfg=cfg, bank=None,
                        history=history, rng_state=None, stage_elapsed=elapsed0 + time.time() - t_stage)
    if stage == "done":
        torch.save({"model": model.state_dict(), "config": config_dict(cfg), "history": history,
                    "heightmap": prep.spec.to_manifest(), "constant_terms": model.decoder.constant_terms,
                    "identity_codes": prep.unit_model.identity_codes,
                    "identity_ids": prep.unit_model.identity_ids},
                   cfg.run_dir / "final.pt")
        log("saved final.pt")
    return ckpt_path


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, default=TrainConfig().run_dir)
    p.add_argument("--resume", action="store_true")
    p.add_argument("--pretrain-steps", type=int)
    p.add_argument("--finetune-steps", type=int)
    p.add_argument("--batch-size", type=int)
    p.add_argument("--optimizer", choices=["adam", "adadelta"])
    p.add_argument("--width", type=int)
    p.add_argument("--pool-copies", type=int)
    p.add_argument("--latent-lambda", type=float)
    p.add_argument("--small", action="store_true")
    p.add_argument("--init-run", type=Path, help="warm start from <run>/pretrained.pt, reusing its heightmap spec and pool")
    p.add_argument("--max-seconds", type=float, help="stop (and checkpoint) after this many seconds of this invocation")
    p.add_argument("--pretrain-seconds", type=float)
    p.add_argument("--finetune-seconds", type=float)
    a = p.parse_args(argv)
    kw = {"run_dir": a.run}
    for k in ("pretrain_steps", "finetune_steps", "batch_size", "optimizer", "width", "pool_copies", "latent_lambda",
              "pretrain_seconds", "finetune_seconds"):
        if getattr(a, k) is not None:
            kw[k] = getattr(a, k)
    if a.optimizer == "adadelta":
        kw.setdefault("lr_pretrain", 0.01)
        kw.setdefault("lr_finetune", 1.0)
    kw["small"] = a.small
    if a.init_run is not None:
        import shutil
        kw["init_state"] = a.init_run / "pretrained.pt"
        hs = torch.load(a.init_run / "final.pt", map_location="cpu", weights_only=False)["heightmap"]
        kw["heightmap"] = HeightmapSpec.from_manifest(hs)
        a.run.mkdir(parents=True, exist_ok=True)
        if not (a.run / "data_cache.npz").exists():
            shutil.copy(a.init_run / "data_cache.npz", a.run / "data_cache.npz")
    train(TrainConfig(**kw), resume=a.resume, max_seconds=a.max_seconds)



def load_trained(run_dir: Path, *, checkpoint: str = "final.pt") -> tuple[MultilinearAutoencoder, dict]:
    """Rebuild the autoencoder of a run from its checkpoint (``final.pt`` or ``last.pt``)."""
    st = torch.load(Path(run_dir) / checkpoint, map_location="cpu", weights_only=False)
    cfg = st["config"]
    sd = st["model"]
    n3, rank = sd["decoder.basis"].shape
    c = 1 if st.get("constant_terms", False) else 0
    _, d_id, d_exp = (k - c for k in sd["decoder.core"].shape)
    dec = MultilinearDecoder(n_vertices=n3 // 3, d_id=d_id, d_exp=d_exp, rank=rank, constant_terms=bool(c))
    enc = HeightmapEncoder(d_id=d_id, d_exp=d_exp, width=cfg["width"], input_pool=cfg["input_pool"])
    m = MultilinearAutoencoder(enc, dec)
    m.load_state_dict(sd)
    m.eval()
    return m, st


if __name__ == "__main__":
    main(sys.argv[1:])
