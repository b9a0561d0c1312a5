"""Minimal PLY reading and writing: vertex x, y, z (float32 or float64) and a face list of vertex indices.

Writes ``binary_little_endian`` (default) or ``ascii`` PLY 1.0 with ``element vertex`` (``float x, y, z``)
and ``element face`` (``list uchar int vertex_indices``). Reads both encodings and big-endian, any
scalar vertex properties (only x, y, z are returned), and polygon faces (fan-triangulated). Units are
whatever the file's coordinates are in: PLY carries none.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["write_ply", "read_ply", "PlyError"]

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
          "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
          "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


class PlyError(ValueError):
    """A file that is not a readable PLY (empty, truncated, malformed header)."""


def write_ply(path: Path, vertices: np.ndarray, triangles: np.ndarray | None = None, *, binary: bool = True,
              comment: str | None = None) -> None:
    """Write ``vertices`` (n, 3) as float32 and ``triangles`` (m, 3) as ``list uchar int``."""
    v = np.ascontiguousarray(np.asarray(vertices, np.float32).reshape(-1, 3))
    t = np.zeros((0, 3), np.int32) if triangles is None else np.asarray(triangles, np.int32).reshape(-1, 3)
    head = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0"]
    if comment:
        head += [f"comment {line}" for line in comment.splitlines()]
    head += [f"element vertex {len(v)}", "property float x", "property float y", "property float z",
             f"element face {len(t)}", "property list uchar int vertex_indices", "end_header"]
    header = ("\n".join(head) + "\n").encode("ascii")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        fh.write(header)
        if binary:
            fh.write(v.astype("<f4").tobytes())
            rec = np.zeros(len(t), dtype=[("n", "u1"), ("i", "<i4", (3,))])
            rec["n"] = 3
            rec["i"] = t
            fh.write(rec.tobytes())
        else:
            lines = [f"{x:.6g} {y:.6g} {z:.6g}" for x, y, z in v.tolist()]
            lines += [f"3 {a} {b} {c}" for a, b, c in t.tolist()]
            fh.write(("\n".join(lines) + ("\n" if lines else "")).encode("ascii"))


def _parse_header(data: bytes) -> tuple[str, list, int]:
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise PlyError("not a PLY file (no 'ply' magic or no end_header)")
    nl = data.find(b"\n", end)
    if nl < 0:
        raise PlyError("truncated PLY header")
    fmt = None
    elements: list = []            # [name, count, [(prop name, dtype) | (name, count dtype, item dtype)]]
    for line in data[:end].decode("ascii", errors="replace").splitlines()[1:]:
        w = line.split()
        if not w or w[0] in ("comment", "obj_info"):
            continue
        if w[0] == "format":
            fmt = w[1]
        elif w[0] == "element":
            elements.append([w[1], int(w[2]), []])
        elif w[0] == "property":
            if not elements:
                raise PlyError("property before any element")
            if w[1] == "list":
                elements[-1][2].append((w[4], _TYPES[w[2]], _TYPES[w[3]]))
            else:
                elements[-1][2].append((w[2], _TYPES[w[1]]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise PlyError(f"unknown PLY format {fmt!r}")
    return fmt, elements, nl + 1


def read_ply(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) float64, triangles (m, 3) int64) of a PLY file; raises ``PlyError``."""
    data = Path(path).read_bytes()
    if not data:
        raise PlyError("empty file")
    fmt, elements, pos = _parse_header(data)
    verts = np.zeros((0, 3))
    faces: list[np.ndarray] = []
    if fmt == "ascii":
        tokens = data[pos:].split()
        k = 0
        for name, count, props in elements:
            rows = []
            for _ in range(count):
                row = []
                for p in props:
                    if len(p) == 3:
                        n = int(tokens[k])
                        row.append([float(x) for x in tokens[k + 1:k + 1 + n]])
                        k += 1 + n
                    else:
                        row.append(float(tokens[k]))
                        k += 1
                if k > len(tokens):
                    raise PlyError("truncated ASCII PLY")
                rows.append(row)
            if name == "vertex":
                names = [p[0] for p in props]
                verts = np.array([[r[names.index(c)] for c in "xyz"] for r in rows], np.float64).reshape(-1, 3)
            elif name == "face":
                li = next(i for i, p in enumerate(props) if len(p) == 3)
                faces = [np.asarray(r[li], np.int64) for r in rows]
    else:
        end = "<" if fmt == "binary_little_endian" else ">"
        for name, count, props in elements:
            if all(len(p) == 2 for p in props):
                dt = np.dtype([(p[0], end + p[1]) for p in props])
                need = dt.itemsize * count
                if pos + need > len(data):
                    raise PlyError(f"truncated binary PLY (element {name})")
                arr = np.frombuffer(data, dtype=dt, count=count, offset=pos)
                pos += need
                if name == "vertex":
                    verts = np.stack([arr[c].astype(np.float64) for c in "xyz"], axis=1)
            else:   # a list property: read face records; fast path for all-triangle lists
                (lname, cdt, idt), = [p for p in props if len(p) == 3] if len(props) == 1 else [(None, None, None)]
                if lname is None:
                    raise PlyError("only single-list face elements are supported")
                cdt, idt = np.dtype(end + cdt), np.dtype(end + idt)
                tri = np.dtype([("n", cdt), ("i", idt, (3,))])
                if count and pos + tri.itemsize * count <= len(data):
                    arr = np.frombuffer(data, dtype=tri, count=count, offset=pos)
                    if (arr["n"] == 3).all():
                        pos += tri.itemsize * count
                        if name == "face":
                            faces = [arr["i"].astype(np.int64)]
                        continue
                for _ in range(count):
                    if pos + cdt.itemsize > len(data):
                        raise PlyError(f"truncated binary PLY (element {name})")
                    n = int(np.frombuffer(data, cdt, 1, pos)[0])
                    pos += cdt.itemsize
                    if pos + n * idt.itemsize > len(data):
                        raise PlyError(f"truncated binary PLY (element {name})")
                    if name == "face":
                        faces.append(np.frombuffer(data, idt, n, pos).astype(np.int64))
                    pos += n * idt.itemsize
    tris = []
    for f in faces:
        f = np.asarray(f)
        if f.ndim == 2:
            tris.append(f)
        elif len(f) >= 3:
            tris.append(np.stack([np.full(len(f) - 2, f[0]), f[1:-1], f[2:]], axis=1))
    t = np.concatenate(tris).astype(np.int64) if tris else np.zeros((0, 3), np.int64)
    if t.size and (t.min() < 0 or t.max() >= len(verts)):
        raise PlyError("face index out of range")
    return verts, t
