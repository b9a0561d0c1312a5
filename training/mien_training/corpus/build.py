"""Build (or load from the on-disk cache) the face corpus. See ``corpus/__init__.py``.

Pipeline: load ICT (mm) -> template (face area 0-9408) -> identities (N(0, I) codes, split by
identity) -> sample plan (weights of the 53 units per sample) -> GPA on the rigid skull
vertices -> per identity: deformation transfer of the 53 units (one LU), samples as
``neutral(a) + W @ D(a)``, rigidly aligned, written straight into a memory-mapped
``vertices.npy`` -> statistics (interaction magnitudes, bounding boxes, timings).

Command line (writes the cache and prints the statistics as JSON)::

    python -m mien_training.corpus.build [--small] [--ict PATH] [--cache-dir DIR] [--force]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import CorpusConfig, config_digest, config_to_dict
from .align import apply_rigid, generalized_procrustes
from .expressions import (EMOTIONS, arkit_unit_weights, random_mixture, recipe_weights,
                          tensor_expression_names, tensor_expression_weights)
from .ict import FULL_FACE_VERTEX_COUNT, IctModel, load_ict
from .split import IdentityTable, make_identities
from .template import Template, make_template
from .transfer import IdentitySolver, identity_neutral, make_transfer_setup, transfer_rig, transfer_shapes
from .visemes import VISEME_NAMES, VISEME_RECIPES

__all__ = ["Corpus", "SamplePlan", "build_corpus", "plan_samples", "expression_label_names", "KINDS",
           "CORPUS_FORMAT_VERSION"]

CORPUS_FORMAT_VERSION = 1
KINDS = ("tensor", "arkit", "viseme", "mixture")


@dataclass(frozen=True, kw_only=True)
class SamplePlan:
    identity_id: np.ndarray        # (N,) int32
    expression_label: np.ndarray   # (N,) int32, -1 = unlabelled
    kind: np.ndarray               # (N,) str
    emotion: np.ndarray            # (N,) int8 index into EMOTIONS, -1 if not an emotion sample
    intensity: np.ndarray          # (N,) int8 1..4 (0 for neutral and non-emotion samples)
    expression_weights: np.ndarray  # (N, 53) float64
    tensor_rows: int               # the first tensor_rows samples are the complete tensor


@dataclass(frozen=True, kw_only=True)
class Corpus:
    """The synthetic corpus. All geometry in mm, model frame (see ``corpus/__init__.py``)."""

    config: CorpusConfig
    template: Template
    vertices: np.ndarray            # (N, n, 3) float32 mm (read-only memmap when cached)
    identity_id: np.ndarray         # (N,) int32 index into identity_codes
    expression_label: np.ndarray    # (N,) int32 index into expression_names, -1 = unlabelled
    expression_names: tuple[str, ...]
    kind: np.ndarray                # (N,) str: 'tensor' | 'arkit' | 'viseme' | 'mixture'
    split: np.ndarray               # (N,) str: 'train' | 'val' | 'test' (by identity)
    emotion: np.ndarray             # (N,) int8 index into EMOTIONS or -1
    intensity: np.ndarray           # (N,) int8 1..4 for emotion samples, else 0
    identity_weights: np.ndarray    # (N, 100) float32 ICT identity weights (ground truth)
    expression_weights: np.ndarray  # (N, 53) float32 ICT unit weights (ground truth)
    identity_codes: np.ndarray      # (K, 100) float64 per identity
    identity_split: np.ndarray      # (K,) str
    identity_in_tensor: np.ndarray  # (K,) bool
    tensor_identity_ids: np.ndarray  # (n_id_train,) identity ids of the tensor rows
    arkit_names: tuple[str, ...]    # the 53 ICT unit names (order of expression_weights)
    arkit_units: np.ndarray         # (53, n, 3) float32 generic ICT unit deltas (mm, frame axes)
    rigid_rotation: np.ndarray      # (N, 3, 3) float32 GPA rotation applied (x_frame = x_ict R^T + t)
    rigid_translation: np.ndarray   # (N, 3) float32
    stats: dict = field(default_factory=dict)
    cache_path: Path | None = None

    # --- conveniences -------------------------------------------------------------------
    @property
    def eval_vertex_count(self) -> int:
        return self.template.eval_vertex_count

    @property
    def sample_count(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def tensor_expression_names(self) -> tuple[str, ...]:
        return self.expression_names[: self.tensor_expression_count]

    @property
    def tensor_expression_count(self) -> int:
        return 1 + (len(EMOTIONS) - 1) * len(self.config.samples.intensities)

    @property
    def tensor(self) -> np.ndarray:
        """(n_id_train, 25, n, 3) view of the complete train tensor (identity-major), no copy.
        Expression axis = labels 0..24 (``tensor_expression_names``)."""
        k = len(self.tensor_identity_ids)
        e = self.tensor_expression_count
        return self.vertices[: k * e].reshape(k, e, *self.vertices.shape[1:])

    def indices(self, *, split: str | None = None, kind: str | None = None, labeled: bool | None = None) -> np.ndarray:
        m = np.ones(self.sample_count, bool)
        if split is not None:
            m &= self.split == split
        if kind is not None:
            m &= self.kind == kind
        if labeled is not None:
            m &= (self.expression_label >= 0) == labeled
        return np.nonzero(m)[0]


def expression_label_names(*, intensities, arkit_names) -> tuple[str, ...]:
    return (tensor_expression_names(intensities=intensities) + tuple(f"arkit:{n}" for n in arkit_names)
            + tuple(f"viseme:{n}" for n in VISEME_NAMES))


def _subset(rng: np.random.Generator, n: int, k: int | None) -> np.ndarray:
    if k is None or k >= n:
        return np.arange(n)
    return np.sort(rng.choice(n, size=k, replace=False))


def plan_samples(ids: IdentityTable, *, config: CorpusConfig, arkit_names: tuple[str, ...]) -> SamplePlan:
    sc = config.samples
    names = list(arkit_names)
    t_w, t_emo, t_lvl = tensor_expression_weights(names, intensities=sc.intensities)
    n_t = len(t_w)
    unit_w = arkit_unit_weights(names, intensity=sc.arkit_intensity)
    vis_w = np.stack([recipe_weights(VISEME_RECIPES[v], names) for v in VISEME_NAMES])
    lab_arkit0 = n_t
    lab_vis0 = n_t + len(names)
    rows: dict[str, list] = {k: [] for k in ("id", "label", "kind", "emo", "lvl", "w")}

    def add(i, label, kind, emo, lvl, w):
        rows["id"].append(i)
        rows["label"].append(label)
        rows["kind"].append(kind)
        rows["emo"].append(emo)
        rows["lvl"].append(lvl)
        rows["w"].append(w)

    def add_tensor(i, which):
        for e in which:
            add(i, int(e), "tensor", int(t_emo[e]), int(t_lvl[e]), t_w[e])

    tensor_train = ids.tensor_train_ids
    for i in tensor_train:                     # block 1: the complete train tensor
        add_tensor(i, range(n_t))
    tensor_rows = len(rows["id"])
    for i in range(ids.count):
        rng = np.random.default_rng([sc.seed, int(i)])
        if ids.in_tensor[i]:
            if i not in tensor_train:
                add_tensor(i, range(n_t))
            n_ark, n_vis, n_mix = sc.arkit_per_identity, sc.visemes_per_identity, sc.mixtures_per_identity
        else:
            emo = 1 + _subset(rng, n_t - 1, sc.extra_emotions_per_identity)
            add_tensor(i, np.r_[0, emo])
            n_ark, n_vis, n_mix = sc.extra_arkit_per_identity, sc.extra_visemes_per_identity, sc.extra_mixtures_per_identity
        for j in _subset(rng, len(names), n_ark):
            add(i, lab_arkit0 + int(j), "arkit", -1, 0, unit_w[j])
        for v in _subset(rng, len(VISEME_NAMES), n_vis):
            add(i, lab_vis0 + int(v), "viseme", -1, 0, vis_w[v])
        for _ in range(n_mix):
            add(i, -1, "mixture", -1, 0, random_mixture(names, rng=rng, n_units=sc.mixture_units,
                                                         weight=sc.mixture_weight))
    return SamplePlan(identity_id=np.array(rows["id"], np.int32), expression_label=np.array(rows["label"], np.int32),
                      kind=np.array(rows["kind"]), emotion=np.array(rows["emo"], np.int8),
                      intensity=np.array(rows["lvl"], np.int8), expression_weights=np.stack(rows["w"]),
                      tensor_rows=tensor_rows)


# ------------------------------------------------------------------------------------------
_PIPELINE_MODULES = ("align.py", "build.py", "expressions.py", "ict.py", "split.py", "template.py", "transfer.py",
                     "visemes.py")


def _source_digest() -> str:
    """Hash of this package's sources: editing the corpus code invalidates cached corpora."""
    import hashlib

    h = hashlib.sha256()
    for name in _PIPELINE_MODULES:
        p = Path(__file__).parent / name
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _cache_key(config: CorpusConfig, ict: IctModel) -> str:
    return config_digest(config, extra=f"v{CORPUS_FORMAT_VERSION}:{ict.fingerprint}:{_source_digest()}")


def _save_meta(path: Path, arrays: dict) -> None:
    np.savez(path, **arrays)


def _template_arrays(t: Template) -> dict:
    return {"tpl_positions": t.positions, "tpl_triangles": t.triangles, "tpl_uvs": t.uvs,
            "tpl_landmarks": t.landmarks, "tpl_eval": np.int64(t.eval_vertex_count),
            "tpl_uv_conflicts": t.uv_conflicts, "tpl_origin": t.origin_ict_mm}


def _load(config: CorpusConfig, folder: Path) -> Corpus:
    with np.load(folder / "meta.npz") as z:
        m = {k: z[k] for k in z.files}
    stats = json.loads((folder / "stats.json").read_text())
    tpl = Template(positions=m["tpl_positions"], triangles=m["tpl_triangles"], uvs=m["tpl_uvs"],
                   landmarks=m["tpl_landmarks"], eval_vertex_count=int(m["tpl_eval"]),
                   uv_conflicts=m["tpl_uv_conflicts"], origin_ict_mm=m["tpl_origin"])
    verts = np.load(folder / "vertices.npy", mmap_mode="r")
    ids = m["identity_id"]
    codes = m["identity_codes"]
    return Corpus(config=config, template=tpl, vertices=verts, identity_id=ids, expression_label=m["expression_label"],
                  expression_names=tuple(str(s) for s in m["expression_names"]), kind=m["kind"], split=m["split"],
                  emotion=m["emotion"], intensity=m["intensity"], identity_weights=codes[ids].astype(np.float32),
                  expression_weights=m["expression_weights"], identity_codes=codes, identity_split=m["identity_split"],
                  identity_in_tensor=m["identity_in_tensor"], tensor_identity_ids=m["tensor_identity_ids"],
                  arkit_names=tuple(str(s) for s in m["arkit_names"]), arkit_units=m["arkit_units"],
                  rigid_rotation=m["rigid_rotation"], rigid_translation=m["rigid_translation"], stats=stats,
                  cache_path=folder)


def build_corpus(*, config: CorpusConfig, force: bool = False, progress: bool = False) -> Corpus:
    """Build the corpus described by ``config``, or load it from ``config.cache_dir``.

    The cache folder is ``<cache_dir>/corpus-<hash of config + ICT data>``; with a cache the
    returned ``vertices`` is a read-only memory map. ``force`` rebuilds."""
    t_start = time.perf_counter()
    ict = load_ict(path=config.ict_path, cache_dir=config.cache_dir)
    folder = None
    if config.cache_dir is not None:
        folder = Path(config.cache_dir) / f"corpus-{_cache_key(config, ict)}"
        if (folder / "stats.json").is_file() and not force:
            return _load(config, folder)
    timings: dict[str, float] = {"load_ict_s": time.perf_counter() - t_start}

    t0 = time.perf_counter()
    tpl = make_template(ict)
    n = tpl.vertex_count
    setup = make_transfer_setup(ict, pin_motion_mm=config.transfer.pin_motion_mm)
    ids = make_identities(config.split, n_modes=ict.identity_modes.shape[0])
    plan = plan_samples(ids, config=config, arkit_names=ict.expression_names)
    names = expression_label_names(intensities=config.samples.intensities, arkit_names=ict.expression_names)
    n_samples = len(plan.identity_id)
    timings["setup_s"] = time.perf_counter() - t0

    # ---- rigid alignment (GPA) on skull vertices: pinned in the transfer, so a sample's rigid
    # points are neutral(a) + W @ generic deltas there, known before any transfer
    t0 = time.perf_counter()
    rigid = np.intersect1d(ict.rigid_vertices, setup.pinned)
    rigid = rigid[setup.unit_motion[rigid] < config.align.rigid_motion_mm]
    rigid = rigid[ict.neutral[rigid, 1] >= ict.neutral[ict.landmarks[30], 1]]   # skull above the nose tip: no neck
    id_rigid = np.stack([identity_neutral(ict, c, vertex_count=setup.domain_vertex_count)[rigid] for c in ids.codes])
    gen_rigid = setup.generic_deltas[:, rigid].reshape(len(ict.expression_names), -1)
    pts = id_rigid[plan.identity_id] + (plan.expression_weights @ gen_rigid).reshape(n_samples, len(rigid), 3)
    reference = ict.neutral[rigid] - tpl.origin_ict_mm
    gpa = generalized_procrustes(pts, reference=reference, max_iter=config.align.max_iter, tol_mm=config.align.tol_mm)
    del pts
    timings["gpa_s"] = time.perf_counter() - t0

    # ---- per identity: transfer, synthesise, align, write
    t0 = time.perf_counter()
    tmp = None
    if folder is not None:
        tmp = folder.parent / f"{folder.name}.tmp-{os.getpid()}"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        verts = np.lib.format.open_memmap(tmp / "vertices.npy", mode="w+", dtype=np.float32, shape=(n_samples, n, 3))
    else:
        verts = np.empty((n_samples, n, 3), np.float32)
    gen = setup.generic_deltas[:, :n]                                   # (E, n, 3)
    gen_norm = np.linalg.norm(gen, axis=2)                              # (E, n)
    n_units = gen.shape[0]
    t_w, _, _ = tensor_expression_weights(list(ict.expression_names), intensities=config.samples.intensities)
    n_t = len(t_w)
    ev = tpl.eval_vertex_count
    unit_mean = np.zeros(n_units)
    unit_mean_eval = np.zeros(n_units)
    unit_max = np.zeros(n_units)
    tens_mean = np.zeros(n_t)
    tens_max = np.zeros(n_t)
    tens_rel = np.zeros(n_t)
    per_identity_mean = np.zeros(ids.count)
    lin_gap: list[dict] = []
    order = np.argsort(plan.identity_id, kind="stable")
    bounds = np.searchsorted(plan.identity_id[order], np.arange(ids.count + 1))
    t_transfer = 0.0
    for i in range(ids.count):
        rows = order[bounds[i]: bounds[i + 1]]
        neutral_i = identity_neutral(ict, ids.codes[i], vertex_count=setup.domain_vertex_count)
        tt = time.perf_counter()
        if config.transfer.method == "deformation_transfer":
            solver = IdentitySolver(setup, neutral_i)
            rig = transfer_rig(setup, neutral_i, solver=solver)
        elif config.transfer.method == "additive":
            solver = None
            rig = setup.generic_deltas
        else:
            raise ValueError(f"unknown transfer method {config.transfer.method!r}")
        t_transfer += time.perf_counter() - tt
        face_rig = rig[:, :n]
        x = neutral_i[None, :n] + (plan.expression_weights[rows] @ face_rig.reshape(n_units, -1)).reshape(-1, n, 3)
        verts[rows] = apply_rigid(x, gpa.rotations[rows], gpa.translations[rows]).astype(np.float32)
        # interaction = transferred delta - generic delta, over the face area (ICT frame)
        dd = face_rig - gen
        dn = np.linalg.norm(dd, axis=2)                                  # (E, n)
        unit_mean += dn.mean(axis=1)
        unit_mean_eval += dn[:, :ev].mean(axis=1)
        unit_max = np.maximum(unit_max, dn.max(axis=1))
        td = np.linalg.norm((t_w @ dd.reshape(n_units, -1)).reshape(n_t, n, 3), axis=2)   # (25, n)
        tg = np.linalg.norm((t_w @ gen.reshape(n_units, -1)).reshape(n_t, n, 3), axis=2)
        tens_mean += td.mean(axis=1)
        tens_max = np.maximum(tens_max, td.max(axis=1))
        tens_rel += td.mean(axis=1) / np.maximum(tg.mean(axis=1), 1e-12)
        per_identity_mean[i] = td[1:].mean()
        if solver is not None and len(lin_gap) < 2 and ids.split[i] == "test":
            # how far is "combination of transferred units" from "transfer of the combination"?
            shapes = setup.generic_neutral[None] + (t_w[1:] @ setup.generic_deltas.reshape(n_units, -1)).reshape(
                n_t - 1, setup.domain_vertex_count, 3)
            direct = transfer_shapes(setup, neutral_i, shapes, solver=solver)[:, :n]
            lin = neutral_i[None, :n] + (t_w[1:] @ face_rig.reshape(n_units, -1)).reshape(n_t - 1, n, 3)
            g = np.linalg.norm(direct - lin, axis=2)
            lin_gap.append({"identity": int(i), "mean_mm": float(g.mean()), "max_mm": float(g.max()),
                            "interaction_mean_mm": float(td[1:].mean())})
        if progress and (i % 10 == 0 or i == ids.count - 1):
            print(f"  identity {i + 1}/{ids.count}  ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)
    timings["synthesis_s"] = time.perf_counter() - t0
    timings["transfer_s"] = t_transfer

    # ---- bounding boxes (for the heightmap window), chunked
    t0 = time.perf_counter()
    lo_full = np.full(3, np.inf)
    hi_full = np.full(3, -np.inf)
    lo_eval = np.full(3, np.inf)
    hi_eval = np.full(3, -np.inf)
    for s in range(0, n_samples, 512):
        blk = np.asarray(verts[s: s + 512])
        lo_full = np.minimum(lo_full, blk.min(axis=(0, 1)))
        hi_full = np.maximum(hi_full, blk.max(axis=(0, 1)))
        lo_eval = np.minimum(lo_eval, blk[:, :ev].min(axis=(0, 1)))
        hi_eval = np.maximum(hi_eval, blk[:, :ev].max(axis=(0, 1)))
    timings["bbox_s"] = time.perf_counter() - t0

    k = ids.count
    unit_ref = gen_norm.mean(axis=1)
    stats = {
        "format_version": CORPUS_FORMAT_VERSION,
        "config": config_to_dict(config),
        "ict_fingerprint": ict.fingerprint,
        "sizes": {
            "samples": int(n_samples), "vertices": int(n), "triangles": int(len(tpl.triangles)),
            "eval_vertices": int(ev), "identities": int(k),
            "identities_by_split": {s: int((ids.split == s).sum()) for s in ("train", "val", "test")},
            "tensor_identities": int(len(ids.tensor_train_ids)), "tensor_expressions": int(n_t),
            "samples_by_kind": {kd: int((plan.kind == kd).sum()) for kd in KINDS},
            "samples_by_split": {s: int((ids.split[plan.identity_id] == s).sum()) for s in ("train", "val", "test")},
            "labeled_samples": int((plan.expression_label >= 0).sum()),
            "vertices_bytes": int(n_samples * n * 3 * 4),
        },
        "template": {"uv_conflicts": tpl.uv_conflicts.tolist(), "landmarks_in_eval_region": True,
                     "origin_ict_mm": tpl.origin_ict_mm.tolist()},
        "transfer": {"method": config.transfer.method, "domain_vertices": int(setup.domain_vertex_count),
                     "domain_triangles": int(len(setup.triangles)), "pinned_vertices": int(len(setup.pinned))},
        "gpa": {"rigid_vertices": int(len(rigid)), "rigid_vertex_indices": rigid.tolist(),
                "mean_rigid_points_mm": gpa.mean.tolist(), "iterations": int(gpa.iterations),
                "rms_to_mean_mm_mean": float(gpa.rms_to_mean.mean()), "rms_to_mean_mm_max": float(gpa.rms_to_mean.max()),
                "max_rotation_deg": float(np.degrees(np.arccos(np.clip((np.trace(gpa.rotations, axis1=1, axis2=2) - 1) / 2, -1, 1))).max()),
                "max_translation_mm": float(np.linalg.norm(gpa.translations + tpl.origin_ict_mm, axis=1).max())},
        "interaction": {
            "definition": "|transferred delta - generic ICT delta| per vertex over the full face area (0-9408), "
                          "ICT frame before alignment; mean over vertices then over identities, max over both",
            "units": {nm: {"mean_mm": float(unit_mean[j] / k), "mean_eval_mm": float(unit_mean_eval[j] / k),
                           "max_mm": float(unit_max[j]), "generic_mean_mm": float(unit_ref[j])}
                      for j, nm in enumerate(ict.expression_names)},
            "tensor_expressions": {nm: {"mean_mm": float(tens_mean[e] / k), "max_mm": float(tens_max[e]),
                                        "relative_mean": float(tens_rel[e] / k)}
                                   for e, nm in enumerate(names[:n_t])},
            "overall_emotion_mean_mm": float(tens_mean[1:].sum() / k / (n_t - 1)),
            "overall_emotion_max_mm": float(tens_max[1:].max()),
            "overall_unit_mean_mm": float(unit_mean.sum() / k / n_units),
            "overall_unit_max_mm": float(unit_max.max()),
            "per_identity_emotion_mean_mm": {"min": float(per_identity_mean.min()),
                                             "median": float(np.median(per_identity_mean)),
                                             "max": float(per_identity_mean.max())},
            "linearisation_gap": lin_gap,
        },
        "bbox_mm": {"full_min": lo_full.tolist(), "full_max": hi_full.tolist(),
                    "eval_min": lo_eval.tolist(), "eval_max": hi_eval.tolist()},
        "timings": timings,
    }
    r32 = gpa.rotations.astype(np.float32)
    tr32 = (gpa.translations).astype(np.float32)
    # generic units in the frame's axes (the frame differs from ICT by a translation and the
    # GPA gauge, a rotation very close to identity: use the mean sample rotation)
    r_mean = np.linalg.svd(gpa.rotations.mean(axis=0))
    r_mean = r_mean[0] @ r_mean[2]
    arkit_units = (gen @ r_mean.T).astype(np.float32)
    meta = {"identity_id": plan.identity_id, "expression_label": plan.expression_label,
            "expression_names": np.array(names), "kind": plan.kind, "split": ids.split[plan.identity_id],
            "emotion": plan.emotion, "intensity": plan.intensity,
            "expression_weights": plan.expression_weights.astype(np.float32), "identity_codes": ids.codes,
            "identity_split": ids.split, "identity_in_tensor": ids.in_tensor,
            "tensor_identity_ids": ids.tensor_train_ids.astype(np.int32), "arkit_names": np.array(ict.expression_names),
            "arkit_units": arkit_units, "rigid_rotation": r32, "rigid_translation": tr32, **_template_arrays(tpl)}
    timings["total_s"] = time.perf_counter() - t_start
    if folder is not None:
        verts.flush()
        del verts
        _save_meta(tmp / "meta.npz", meta)
        (tmp / "stats.json").write_text(json.dumps(stats, indent=1))
        try:
            os.replace(tmp, folder) if not folder.exists() else shutil.rmtree(tmp)
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)
        if not (folder / "stats.json").is_file():
            raise RuntimeError(f"corpus cache {folder} incomplete")
        return _load(config, folder)
    ids_arr = plan.identity_id
    return Corpus(config=config, template=tpl, vertices=verts, identity_id=ids_arr,
                  expression_label=plan.expression_label, expression_names=names, kind=plan.kind,
                  split=ids.split[ids_arr], emotion=plan.emotion, intensity=plan.intensity,
                  identity_weights=ids.codes[ids_arr].astype(np.float32),
                  expression_weights=meta["expression_weights"], identity_codes=ids.codes, identity_split=ids.split,
                  identity_in_tensor=ids.in_tensor, tensor_identity_ids=meta["tensor_identity_ids"],
                  arkit_names=tuple(ict.expression_names), arkit_units=arkit_units, rigid_rotation=r32,
                  rigid_translation=tr32, stats=stats, cache_path=None)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--small", action="store_true", help="the small test corpus")
    ap.add_argument("--ict", type=Path, default=None, help="ICT Face Model folder")
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--force", action="store_true")
    a = ap.parse_args(argv)
    cfg = CorpusConfig.small() if a.small else CorpusConfig()
    kw = {}
    if a.ict is not None:
        kw["ict_path"] = a.ict
    if a.cache_dir is not None:
        kw["cache_dir"] = a.cache_dir
    if kw:
        import dataclasses
        cfg = dataclasses.replace(cfg, **kw)
    c = build_corpus(config=cfg, force=a.force, progress=True)
    gpa = {k: v for k, v in c.stats["gpa"].items() if k not in ("rigid_vertex_indices", "mean_rigid_points_mm")}
    print(json.dumps({"cache_path": str(c.cache_path), "gpa": gpa,
                      **{k: c.stats[k] for k in ("sizes", "timings", "bbox_mm")}}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
