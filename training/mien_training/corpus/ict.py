"""Loader of the ICT Face Model (USC ICT-FaceKit, MIT licence), in millimetres.

Two sources are accepted:

* the packed form used in this workspace: a folder holding ``ict_facekit_shapes.npz``
  (``neutral``, ``identity``, ``expression`` absolute positions in cm, plus names),
  ``generic_neutral_mesh.obj`` and ``vertex_indices.json``;
* an original ICT-FaceKit ``FaceXModel/`` folder (or the repository root holding one):
  ``generic_neutral_mesh.obj``, ``identity000.obj`` ... ``identity099.obj``, one OBJ per
  expression named as in ``vertex_indices.json["expressions"]``. Reading those 150 OBJs
  takes a while, so the parsed arrays are cached as an npz under ``cache_dir``.

Everything returned is in millimetres (the ICT data is in centimetres: x10). Modes are
deltas: identity mode k = identity[k] - neutral, expression mode j = expression[j] - neutral;
a face is ``neutral + sum_k a_k id_mode_k + sum_j b_j exp_mode_j`` with a ~ N(0, I) and
b in [0, 1].
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["IctModel", "ObjMesh", "read_obj", "load_ict", "resolve_ict_path", "CM_TO_MM",
           "FULL_FACE_VERTEX_COUNT", "NARROW_FACE_VERTEX_COUNT", "HEAD_NECK_END"]

CM_TO_MM = 10.0
FULL_FACE_VERTEX_COUNT = 9409      # vertices 0..9408: full face area
NARROW_FACE_VERTEX_COUNT = 6706    # vertices 0..6705: narrow face (evaluation region)
HEAD_NECK_END = 11248              # vertices 9409..11247: head and neck

PACKED_NAME = "ict_facekit_shapes.npz"


@dataclass(frozen=True, kw_only=True)
class ObjMesh:
    """Polygons of an OBJ, fan-triangulated, with their texture-coordinate indices."""

    positions: np.ndarray      # (V, 3) float64, file units
    uv_coords: np.ndarray      # (T, 2) float64, the ``vt`` entries
    triangles: np.ndarray      # (m, 3) int64 vertex indices (0-based)
    triangle_uvs: np.ndarray   # (m, 3) int64 vt indices (0-based, -1 where absent)
    polygon_sizes: np.ndarray  # (F,) int64 corner count of each source polygon


@dataclass(frozen=True, kw_only=True)
class IctModel:
    neutral: np.ndarray           # (V, 3) float64 mm
    identity_modes: np.ndarray    # (100, V, 3) float32 mm (deltas)
    expression_modes: np.ndarray  # (53, V, 3) float32 mm (deltas)
    identity_names: tuple[str, ...]
    expression_names: tuple[str, ...]
    mesh: ObjMesh                 # topology + UVs of generic_neutral_mesh.obj (positions in cm)
    landmarks: np.ndarray         # (68,) int64, Multi-PIE order
    rigid_vertices: np.ndarray    # ICT "idx_to_rigid_verts"
    source: str                   # "packed" | "facex"
    fingerprint: str              # short hash identifying the data (cache key)

    @property
    def vertex_count(self) -> int:
        return int(self.neutral.shape[0])

    def expression_index(self, name: str) -> int:
        return self.expression_names.index(name)


def read_obj(path: Path, *, positions_only: bool = False) -> ObjMesh | np.ndarray:
    """Parse a Wavefront OBJ (``v``, ``vt``, ``f``); polygons are fan-triangulated
    (0, k, k+1), which keeps their orientation. ``positions_only`` returns just (V, 3)."""
    vs: list[str] = []
    vts: list[str] = []
    tri_v: list[tuple[int, int, int]] = []
    tri_t: list[tuple[int, int, int]] = []
    sizes: list[int] = []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            if line.startswith("v "):
                vs.append(line[2:])
            elif positions_only:
                continue
            elif line.startswith("vt "):
                vts.append(line[3:])
            elif line.startswith("f "):
                corners = line.split()[1:]
                vi = []
                ti = []
                for c in corners:
                    parts = c.split("/")
                    vi.append(int(parts[0]))
                    ti.append(int(parts[1]) if len(parts) > 1 and parts[1] else 0)
                nv = len(vs)
                nt = len(vts)
                vi = [v - 1 if v > 0 else nv + v for v in vi]
                ti = [(t - 1 if t > 0 else nt + t) if t != 0 else -1 for t in ti]
                sizes.append(len(vi))
                for k in range(1, len(vi) - 1):
                    tri_v.append((vi[0], vi[k], vi[k + 1]))
                    tri_t.append((ti[0], ti[k], ti[k + 1]))
    pos = np.array([s.split()[:3] for s in vs], dtype=np.float64).reshape(-1, 3)
    if positions_only:
        return pos
    uv = np.array([s.split()[:2] for s in vts], dtype=np.float64).reshape(-1, 2)
    return ObjMesh(positions=pos, uv_coords=uv, triangles=np.array(tri_v, dtype=np.int64).reshape(-1, 3),
                   triangle_uvs=np.array(tri_t, dtype=np.int64).reshape(-1, 3),
                   polygon_sizes=np.array(sizes, dtype=np.int64))


def resolve_ict_path(path: Path) -> tuple[str, Path]:
    """Return ("packed", folder) or ("facex", FaceXModel folder) for ``path``."""
    path = Path(path)
    if path.is_file() and path.name.endswith(".npz"):
        return "packed", path.parent
    if (path / PACKED_NAME).is_file():
        return "packed", path
    for cand in (path, path / "FaceXModel"):
        if (cand / "generic_neutral_mesh.obj").is_file() and (cand / "identity000.obj").is_file():
            return "facex", cand
    raise FileNotFoundError(
        f"no ICT Face Model at {path}: expected {PACKED_NAME} or an ICT-FaceKit FaceXModel/ folder")


def _file_fingerprint(p: Path) -> str:
    h = hashlib.sha256()
    st = p.stat()
    h.update(f"{p.name}:{st.st_size}".encode())
    with open(p, "rb") as fh:
        h.update(fh.read(1 << 20))
        if st.st_size > (1 << 20):
            fh.seek(-(1 << 20), 2)
            h.update(fh.read(1 << 20))
    return h.hexdigest()[:16]


def _load_facex_arrays(folder: Path, expression_names: list[str], cache_dir: Path | None) -> dict:
    ids = sorted(folder.glob("identity[0-9][0-9][0-9].obj"))
    if not ids:
        raise FileNotFoundError(f"no identityNNN.obj in {folder}")
    key = hashlib.sha256("|".join(f"{p.name}:{p.stat().st_size}" for p in ids).encode()).hexdigest()[:16]
    cache = None
    if cache_dir is not None:
        cache = Path(cache_dir) / f"ict-facex-{key}.npz"
        if cache.is_file():
            with np.load(cache) as z:
                return {k: z[k] for k in z.files}
    neutral = read_obj(folder / "generic_neutral_mesh.obj", positions_only=True)
    identity = np.stack([read_obj(p, positions_only=True) for p in ids]).astype(np.float32)
    expression = np.stack([read_obj(folder / f"{n}.obj", positions_only=True) for n in expression_names])
    out = {"neutral": neutral.astype(np.float32), "identity": identity, "expression": expression.astype(np.float32),
           "identity_names": np.array([p.stem for p in ids]), "expression_names": np.array(expression_names)}
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".tmp.npz")
        np.savez(tmp, **out)
        tmp.replace(cache)
    return out


def load_ict(*, path: Path, cache_dir: Path | None = None) -> IctModel:
    """Load the ICT Face Model from ``path`` (see module docstring), in millimetres."""
    kind, folder = resolve_ict_path(path)
    with open(folder / "vertex_indices.json", encoding="utf-8") as fh:
        vi = json.load(fh)
    if kind == "packed":
        npz = folder / PACKED_NAME
        with np.load(npz) as z:
            arr = {k: z[k] for k in ("neutral", "identity", "expression", "identity_names", "expression_names")}
        fp = _file_fingerprint(npz)
    else:
        arr = _load_facex_arrays(folder, list(vi["expressions"]), cache_dir)
        fp = hashlib.sha256(arr["neutral"].tobytes()[:1 << 20]).hexdigest()[:16]
    mesh = read_obj(folder / "generic_neutral_mesh.obj")
    neutral = arr["neutral"].astype(np.float64) * CM_TO_MM
    identity = (arr["identity"].astype(np.float64) * CM_TO_MM - neutral[None]).astype(np.float32)
    expression = (arr["expression"].astype(np.float64) * CM_TO_MM - neutral[None]).astype(np.float32)
    if mesh.positions.shape[0] != neutral.shape[0]:
        raise ValueError(f"OBJ has {mesh.positions.shape[0]} vertices, shapes have {neutral.shape[0]}")
    exp_names = tuple(str(s) for s in arr["expression_names"])
    if list(exp_names) != list(vi["expressions"]):
        raise ValueError("expression order of the shapes differs from vertex_indices.json")
    return IctModel(neutral=neutral, identity_modes=identity, expression_modes=expression,
                    identity_names=tuple(str(s) for s in arr["identity_names"]), expression_names=exp_names,
                    mesh=mesh, landmarks=np.asarray(vi["idx_to_landmark_verts"], dtype=np.int64),
                    rigid_vertices=np.asarray(vi["idx_to_rigid_verts"], dtype=np.int64), source=kind,
                    fingerprint=fp)
