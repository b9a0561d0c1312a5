"""The shipped ict-gan's training recipe as one program, on one device, with its result packed for transfer.

    python -m mien_training.gan.recipe train --root runs/gan/recipe_seed0 [--device cuda] [--seed N] [--threads N]
        [--fork-step 2400] [--steps 7000] [--keep-steps 5100,...,7000] [--pack-dir DIR] [--part-mib 15]
        [--time-budget-s S]     (exit 3: stopped by the budget with its checkpoint saved; run it again to go on)
    python -m mien_training.gan.recipe unpack --pack-dir DIR --root runs/gan/recipe_seed0

What it trains (the README's ict-gan commands, which grew over several sessions on a 2-core CPU, in one go):

1. ``<root>/plain``: a new run with the thesis' settings plus the same-identity pair critic (``lambda_pair`` 1,
   ``gan/pair_critic.py``) to ``fork_step`` (2400) G steps;
2. ``<root>/fork``: a fork of that checkpoint (``gan.train --fork-from``) with the output subspace in training
   (0.1 mm, ``gan/output_subspace.py``) to ``steps`` (7000), keeping the checkpoints of ``keep_steps``;
3. ``<root>/average.pt``: the weight average of the kept generators (``gan/weight_average.py``), the generator
   that ships (``export.gan_bundle --run <root>/average.pt``).

:class:`RecipeConfig`'s defaults are the shipped bundle's settings (a test compares the fork's config with the
settings table of ``assets/models/ict-gan/MODEL_CARD.md``); ``seed`` changes the training seed (the label
codes, initial weights and every draw), so several trainings of one recipe can be compared.

Packing (``--pack-dir``), for a machine whose outputs come back as a few files of bounded size (the device tool:
at most 8 files of 16 MiB): the average's generator *parameters* in float16 (the bundle's weights are float16
anyway; buffers such as the reference mesh and the output subspace stay float32), the checkpoint's bytes split
into parts of at most ``part_mib`` MiB, and the fork's ``history.jsonl`` and both runs' ``metrics.jsonl`` (as
``fork_history.jsonl``, ``plain_metrics.jsonl``, ``fork_metrics.jsonl``), listed with their sha256 in
``pack.json``. ``unpack`` checks the parts against ``pack.json``, joins them, widens the parameters back to
float32 and writes ``<root>/average.pt`` (its ``averaged_from`` paths rewritten to ``<root>/fork``) and the
side files, so the export finds the run's history as it would on the training machine.

Must not depend on the app or the renderer.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import io
import json
import pickle
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from .checkpoint import CHECKPOINT_NAME, FORMAT, checkpoint_path
from .config import GanConfig
from .train import run as train_run
from .train import training_device_arg
from .weight_average import AVERAGED_FROM, average_checkpoints

__all__ = ["RecipeConfig", "RecipeResult", "PackError", "recipe_configs", "train_recipe", "pack_average",
           "unpack_average"]

PACK_FORMAT = "mien-gan-recipe-pack"
UNFINISHED = 3   # the CLI's exit status when --time-budget-s stopped the training before its end
# generator tensors that are buffers, kept float32 in a pack (gan.generator.Generator)
_BUFFERS = ("reference", "output_mean", "output_basis")
_SIDE_FILES = {"fork_history.jsonl": ("fork", "history.jsonl"), "plain_metrics.jsonl": ("plain", "metrics.jsonl"),
               "fork_metrics.jsonl": ("fork", "metrics.jsonl")}


@dataclass(frozen=True, kw_only=True)
class RecipeConfig:
    """The shipped ict-gan's recipe (defaults: the shipped bundle's settings)."""

    fork_step: int = 2400                  # the plain run's length; the fork starts from its last checkpoint
    steps: int = 7000                      # the fork's final G step
    keep_steps: tuple[int, ...] = (5100, 5400, 5700, 6000, 6300, 6600, 7000)   # averaged (>= 2 of them)
    lambda_pair: float = 1.0
    output_subspace_tolerance_mm: float = 0.1
    seed: int = 0
    threads: int = 2                       # torch CPU threads (the data path; all of it on a CPU run)
    base: GanConfig = dataclasses.field(default_factory=GanConfig)   # every other setting

    def __post_init__(self) -> None:
        if not 0 < self.fork_step < self.steps:
            raise ValueError(f"need 0 < fork_step < steps, got {self.fork_step} and {self.steps}")
        kept = sorted(set(self.keep_steps))
        if len(kept) < 2 or kept[0] <= self.fork_step or kept[-1] > self.steps:
            raise ValueError(f"keep_steps must hold >= 2 steps in ({self.fork_step}, {self.steps}], got {self.keep_steps}")


@dataclass(frozen=True)
class RecipeResult:
    """Where a (possibly partial) recipe training stands. ``finished`` False: the time budget ran out in
    ``stage`` (``"plain"`` or ``"fork"``) at G step ``step``, the checkpoint is saved, there is no average yet,
    and the same call again continues it."""

    plain_run: Path
    fork_run: Path
    average: Path | None
    kept: tuple[Path, ...]
    seconds: float
    device: str
    finished: bool = True
    stage: str = "fork"
    step: int = 0


class PackError(ValueError):
    """A pack folder that is incomplete, altered or not a recipe pack."""


def recipe_configs(recipe: RecipeConfig) -> tuple[GanConfig, GanConfig]:
    """(plain run's config, fork's config)."""
    b = recipe.base
    optim = dataclasses.replace(b.optim, seed=recipe.seed, threads=recipe.threads)
    plain = dataclasses.replace(b, loss=dataclasses.replace(b.loss, lambda_pair=recipe.lambda_pair),
                                optim=dataclasses.replace(optim, steps=recipe.fork_step, keep_steps=()))
    fork = dataclasses.replace(plain, generator=dataclasses.replace(
        plain.generator, output_subspace_tolerance_mm=recipe.output_subspace_tolerance_mm),
        optim=dataclasses.replace(optim, steps=recipe.steps, keep_steps=tuple(sorted(set(recipe.keep_steps)))))
    return plain, fork


def train_recipe(*, recipe: RecipeConfig, root: Path, device: str = "cpu", data=None, stop_at: float | None = None,
                 out=sys.stdout) -> RecipeResult:
    """Train the recipe under ``root`` (resuming whatever part of it is already there) and write the average.
    ``data``: a ``gan.train.TrainData`` (default: the cached corpus, built if absent). ``stop_at``: a wall-clock
    time (``time.time()``) after which no further G step starts (``gan.train.run``) and no fork is set up; a run
    stopped by it is saved, the recipe goes no further (the fork never starts from an unfinished plain run, no
    average is made of missing checkpoints) and the result says ``finished=False``: the same call again
    continues. The budget is checked between steps only: a fork's setup (the output-subspace fit, 218-226 s on
    this project's 2-core CPU) that starts inside the budget runs to its end."""
    plain_cfg, fork_cfg = recipe_configs(recipe)
    plain_dir, fork_dir = root / "plain", root / "fork"
    t0 = time.time()
    kept = tuple(fork_dir / f"checkpoint_step{s}.pt" for s in fork_cfg.optim.keep_steps)

    def result(*, stage: str, step: int, average: Path | None) -> RecipeResult:
        return RecipeResult(plain_run=plain_dir, fork_run=fork_dir, average=average, kept=kept,
                            seconds=round(time.time() - t0, 1), device=str(device), finished=average is not None,
                            stage=stage, step=step)

    if data is None:
        from .train import load_training_data
        data = load_training_data(config=plain_cfg)
    if not checkpoint_path(fork_dir).exists():
        plain = train_run(run_dir=plain_dir, config=plain_cfg, resume=True, data=data, device=device,
                          stop_at=stop_at, out=out)
        if plain.step < plain_cfg.optim.steps or (stop_at is not None and time.time() >= stop_at):
            # unfinished, or finished with no budget left for the fork's setup (its output-subspace fit takes
            # minutes and cannot stop half-way)
            return result(stage="plain", step=plain.step, average=None)
        fork = train_run(run_dir=fork_dir, config=fork_cfg, resume=False, data=data, device=device, stop_at=stop_at,
                         out=out, fork_from=checkpoint_path(plain_dir))
    else:
        fork = train_run(run_dir=fork_dir, config=fork_cfg, resume=True, data=data, device=device, stop_at=stop_at,
                         out=out)
    if fork.step < fork_cfg.optim.steps:
        return result(stage="fork", step=fork.step, average=None)
    return result(stage="fork", step=fork.step, average=average_checkpoints(list(kept), out=root / "average.pt"))


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def pack_average(*, root: Path, pack_dir: Path, part_mib: float = 15.0, extra: dict | None = None) -> dict:
    """Pack ``<root>/average.pt`` and the runs' side files into ``pack_dir`` (see the module doc); returns
    ``pack.json``'s content. ``extra``: more plain entries for ``pack.json`` (e.g. timings)."""
    try:
        payload = torch.load(root / "average.pt", map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, pickle.UnpicklingError) as e:
        raise PackError(f"{root / 'average.pt'} cannot be read ({e})") from e
    if not isinstance(payload, dict) or payload.get("format") != FORMAT or AVERAGED_FROM not in payload:
        raise PackError(f"{root / 'average.pt'} is not a weight-averaged GAN checkpoint")
    size = int(part_mib * 2 ** 20)
    if size <= 0:
        raise PackError("part_mib must be > 0")
    narrowed = [k for k, v in payload["generator"].items() if k not in _BUFFERS and v.dtype == torch.float32]
    payload["generator"] = {k: (v.half() if k in narrowed else v) for k, v in payload["generator"].items()}
    payload["packed_float16"] = narrowed
    buf = io.BytesIO()
    torch.save(payload, buf)
    blob = buf.getvalue()
    pack_dir.mkdir(parents=True, exist_ok=True)
    parts = []
    for k, s in enumerate(range(0, len(blob), size)):
        name = f"average.pt.part{k}"
        chunk = blob[s:s + size]
        (pack_dir / name).write_bytes(chunk)
        parts.append({"file": name, "bytes": len(chunk), "sha256": _sha256(chunk)})
    side = []
    for name, (run, fname) in _SIDE_FILES.items():
        src = root / run / fname
        if src.is_file():
            data = src.read_bytes()
            (pack_dir / name).write_bytes(data)
            side.append({"file": name, "bytes": len(data), "sha256": _sha256(data)})
    info = {"format": PACK_FORMAT, "sha256": _sha256(blob), "bytes": len(blob), "parts": parts, "side_files": side,
            "float16_parameters": narrowed, **(extra or {})}
    (pack_dir / "pack.json").write_text(json.dumps(info, indent=1))
    return info


def unpack_average(*, pack_dir: Path, root: Path) -> Path:
    """Reassemble a pack into ``<root>/average.pt`` (parameters float32 again) and the side files. A missing,
    altered or malformed pack is a :class:`PackError` and nothing is written; so is a ``root`` that holds a
    training run (a ``checkpoint.pt`` in ``plain/`` or ``fork/``) or side files other than the pack's, which
    the unpacking would overwrite (unpacking the same pack again is fine)."""
    try:
        info = json.loads((pack_dir / "pack.json").read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise PackError(f"{pack_dir}: no readable pack.json ({e})") from e
    if not isinstance(info, dict) or info.get("format") != PACK_FORMAT:
        got = info.get("format") if isinstance(info, dict) else type(info).__name__
        raise PackError(f"{pack_dir}/pack.json is not a {PACK_FORMAT} (format={got!r})")
    try:
        blob, side = _read_pack(pack_dir, info)
    except (KeyError, TypeError, AttributeError) as e:
        raise PackError(f"{pack_dir}/pack.json lacks or mangles an entry ({e!r})") from e
    for run in ("plain", "fork"):
        if checkpoint_path(root / run).exists():
            raise PackError(f"{root / run} holds a training run ({CHECKPOINT_NAME}): unpack into another --root, "
                            "its history and metrics would be overwritten")
    for name, data in side.items():
        dst = root.joinpath(*_SIDE_FILES[name])
        if dst.exists() and dst.read_bytes() != data:
            raise PackError(f"{dst} exists and is not this pack's {name}: unpack into another --root")
    try:
        payload = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
        widened = set(payload.pop("packed_float16", []))
        payload["generator"] = {k: (v.float() if k in widened else v) for k, v in payload["generator"].items()}
        fork_dir = root / "fork"
        payload[AVERAGED_FROM] = [dict(a, path=str(fork_dir / Path(str(a["path"])).name))
                                  for a in payload[AVERAGED_FROM]]
    except (RuntimeError, pickle.UnpicklingError, KeyError, TypeError, AttributeError) as e:
        raise PackError(f"{pack_dir}: the joined parts are not a weight-averaged GAN checkpoint ({e!r})") from e
    fork_dir.mkdir(parents=True, exist_ok=True)
    (root / "plain").mkdir(parents=True, exist_ok=True)
    for name, data in side.items():
        root.joinpath(*_SIDE_FILES[name]).write_bytes(data)
    out = root / "average.pt"
    tmp = out.with_name(out.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(out)
    return out


def _read_pack(pack_dir: Path, info: dict) -> tuple[bytes, dict[str, bytes]]:
    """(joined checkpoint bytes, side file name -> bytes) of a pack, each file checked against ``pack.json``."""

    def read_checked(entry: dict) -> bytes:
        name = str(entry["file"])
        if Path(name).name != name or name in ("", ".", ".."):
            raise PackError(f"{pack_dir}/pack.json names {name!r}: not a file of the pack folder")
        f = pack_dir / name
        if not f.is_file():
            raise PackError(f"{f} is missing")
        data = f.read_bytes()
        if _sha256(data) != entry["sha256"]:
            raise PackError(f"{f} does not match pack.json (sha256)")
        return data

    side_entries = list(info.get("side_files", []))
    for e in side_entries:
        if str(e["file"]) not in _SIDE_FILES:
            raise PackError(f"{pack_dir}/pack.json lists a side file {e['file']!r} this version does not know")
    blob = b"".join(read_checked(p) for p in info["parts"])
    if _sha256(blob) != info["sha256"]:
        raise PackError(f"{pack_dir}: the joined parts do not match pack.json")
    return blob, {str(e["file"]): read_checked(e) for e in side_entries}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mien_training.gan.recipe", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train the recipe under --root (resumes what is there) and average")
    t.add_argument("--root", type=Path, required=True)
    t.add_argument("--device", default="cpu", type=training_device_arg)
    t.add_argument("--seed", type=int, default=RecipeConfig().seed)
    t.add_argument("--threads", type=int, default=RecipeConfig().threads)
    t.add_argument("--fork-step", type=int, default=RecipeConfig().fork_step, help="(default: the shipped recipe's)")
    t.add_argument("--steps", type=int, default=RecipeConfig().steps, help="(default: the shipped recipe's)")
    t.add_argument("--keep-steps", default=",".join(map(str, RecipeConfig().keep_steps)),
                   help="comma-separated steps averaged (default: the shipped recipe's)")
    t.add_argument("--pack-dir", type=Path, default=None, help="also pack the average into this folder")
    t.add_argument("--part-mib", type=float, default=15.0)
    t.add_argument("--time-budget-s", type=float, default=None,
                   help="start no G step after this many seconds from now; the run stops with its checkpoint "
                        "saved and the command exits with 3: the same command again continues it")
    u = sub.add_parser("unpack", help="reassemble a pack into --root/average.pt")
    u.add_argument("--pack-dir", type=Path, required=True)
    u.add_argument("--root", type=Path, required=True)
    a = ap.parse_args(argv)
    if a.cmd == "unpack":
        try:
            path = unpack_average(pack_dir=a.pack_dir, root=a.root)
        except PackError as e:
            ap.error(str(e))
        print(f"[recipe] unpacked {path}")
        return 0
    device = torch.device(a.device)
    try:
        recipe = RecipeConfig(seed=a.seed, threads=a.threads, fork_step=a.fork_step, steps=a.steps,
                              keep_steps=tuple(int(x) for x in a.keep_steps.split(",") if x.strip()))
    except ValueError as e:
        ap.error(str(e))
    torch.set_num_threads(a.threads)
    stop_at = None if a.time_budget_s is None else time.time() + a.time_budget_s
    res = train_recipe(recipe=recipe, root=a.root, device=str(device), stop_at=stop_at)
    if not res.finished:
        print(f"[recipe] time budget ({a.time_budget_s:g} s) reached in the {res.stage} run at step {res.step} "
              f"(of {recipe.fork_step if res.stage == 'plain' else recipe.steps}); its checkpoint is saved: run the "
              f"same command again to continue", flush=True)
        return UNFINISHED
    print(f"[recipe] {res.average} from {len(res.kept)} kept generators; {res.seconds:.0f} s on {res.device}",
          flush=True)
    if a.pack_dir is not None:
        info = pack_average(root=a.root, pack_dir=a.pack_dir, part_mib=a.part_mib,
                            extra={"seconds_last_call": res.seconds, "device": res.device, "seed": a.seed,
                                   "torch": torch.__version__,
                                   "gpu": torch.cuda.get_device_name(device) if device.type == "cuda" else None})
        print(f"[recipe] packed {info['bytes']} bytes in {len(info['parts'])} part(s) into {a.pack_dir}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
