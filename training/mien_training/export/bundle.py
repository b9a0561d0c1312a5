"""Write a mien model bundle (docs/bundle-format.md, format v1) for the multilinear autoencoder.

    python -m mien_training.export --run training/runs/mae --out assets/models/ict-mae

(see ``export/__main__.py``). ``write_bundle`` is the library entry point.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..mae import HeightmapEncoder, MultilinearDecoder
from .onnx_export import export_decoder, export_encoder, graph_io

MAX_FILE_BYTES = 32 * 1024 * 1024


@dataclass
class BundleContent:
    bundle_id: str
    display_name: str
    template_positions: np.ndarray      # (n, 3) mm
    triangles: np.ndarray               # (m, 3)
    uvs: np.ndarray                     # (n, 2)
    landmarks: np.ndarray               # (68,)
    eval_region_vertices: int
    priors: dict[str, tuple[np.ndarray, np.ndarray]]   # factor -> (mean, std)
    presets: list[dict]                 # {name, group, factor, code, description}
    heightmap: dict | None              # manifest "heightmap" object (None: no encoder)
    model_card: str
    kind: str = "multilinear_autoencoder"
    component_names: dict[str, list[str]] = field(default_factory=dict)   # factor -> one name per dimension
    factor_descriptions: dict[str, str] = field(default_factory=lambda: {
        "identity": "identity code of the multilinear model (mode 2), learned by the multilinear autoencoder",
        "expression": "expression code of the multilinear model (mode 3), learned by the multilinear autoencoder",
    })


def write_obj(path: Path, positions: np.ndarray, triangles: np.ndarray, uvs: np.ndarray) -> None:
    lines = ["# mien template: positions in mm (+y up, +z out of the face), one vt per vertex"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.asarray(positions, np.float64)]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in np.asarray(uvs, np.float64)]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in np.asarray(triangles, np.int64)]
    path.write_text("\n".join(lines) + "\n")


def write_multilinear_bin(path: Path, dec: MultilinearDecoder, *, basis_fp16: bool = True) -> dict:
    """mean, basis, core as little-endian row-major tensors; the basis as float16 when its
    values are exactly float16 (the exporter rounds the weights), else float32."""
    t = dec.numpy_tensors()
    off = 0
    tensors = {}
    with open(path, "wb") as f:
        for name in ("mean", "basis", "core"):
            a = np.ascontiguousarray(t[name], dtype="<f4")
            entry = {"offset": off, "shape": list(a.shape)}
            if name == "basis" and basis_fp16 and np.array_equal(a.astype("<f2").astype("<f4"), a):
                a = np.ascontiguousarray(a.astype("<f2"))
                entry["dtype"] = "float16"
            tensors[name] = entry
            f.write(a.tobytes(order="C"))
            off += a.nbytes
    return tensors


def _io_entries(desc: list, meanings: dict[str, str]) -> list[dict]:
    return [{"name": n, "shape": dims, "dtype": "float32" if t == "float" else t, "meaning": meanings[n]}
            for n, t, dims in desc]


def write_bundle(out: Path, *, decoder: MultilinearDecoder, encoder: HeightmapEncoder | None,
                 content: BundleContent) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    n = decoder.n_vertices
    if content.template_positions.shape != (n, 3):
        raise ValueError("template and decoder vertex counts differ")
    write_obj(out / "template.obj", content.template_positions, content.triangles, content.uvs)
    export_decoder(decoder, out / "decoder.onnx")
    meanings = {"identity": f"identity code ({decoder.d_id})", "expression": f"expression code ({decoder.d_exp})",
                "vertices": "vertex positions in mm, template order",
                "heightmap": "heightmap, see docs/heightmap.md and the manifest's heightmap object"}
    graphs = {"decoder": {"file": "decoder.onnx",
                          "inputs": _io_entries(graph_io(out / "decoder.onnx")["inputs"], meanings),
                          "outputs": _io_entries(graph_io(out / "decoder.onnx")["outputs"], meanings)}}
    if encoder is not None:
        export_encoder(encoder, out / "encoder.onnx", resolution=int(content.heightmap["resolution"]))
        io = graph_io(out / "encoder.onnx")
        graphs["encoder"] = {"file": "encoder.onnx", "inputs": _io_entries(io["inputs"], meanings),
                             "outputs": _io_entries(io["outputs"], meanings)}
    tensors = write_multilinear_bin(out / "multilinear.bin", decoder)
    factors = []
    for name, dim in (("identity", decoder.d_id), ("expression", decoder.d_exp)):
        mu, sd = content.priors[name]
        mu = np.asarray(mu, np.float64)
        sd = np.asarray(sd, np.float64)
        if mu.shape != (dim,) or sd.shape != (dim,) or not np.all(np.isfinite(mu)) or not np.all(sd > 0):
            raise ValueError(f"bad prior for {name}")
        f = {"name": name, "dim": dim, "description": content.factor_descriptions[name],
             "prior": {"mean": [float(x) for x in mu], "std": [float(x) for x in sd]}}
        if name in content.component_names:
            cn = [str(c) for c in content.component_names[name]]
            if len(cn) != dim or len(set(cn)) != dim:
                raise ValueError(f"component_names of {name}: need {dim} unique names")
            f["component_names"] = cn
        factors.append(f)
    dims = {f["name"]: f["dim"] for f in factors}
    presets = []
    for p in content.presets:
        code = np.asarray(p["code"], np.float64)
        if p["factor"] not in dims or code.shape != (dims[p["factor"]],) or not np.all(np.isfinite(code)):
            raise ValueError(f"bad preset {p['name']}")
        presets.append({"name": p["name"], "group": p["group"], "factor": p["factor"],
                        "code": [float(x) for x in code], "description": p.get("description", "")})
    manifest = {
        "format": "mien-bundle",
        "format_version": 1,
        "id": content.bundle_id,
        "display_name": content.display_name,
        "kind": content.kind,
        "units": "mm",
        "model_card": "MODEL_CARD.md",
        "template": {
            "mesh": "template.obj",
            "vertex_count": int(n),
            "triangle_count": int(len(content.triangles)),
            "landmarks": [int(i) for i in content.landmarks],
            "evaluation_region": {"name": "narrow_face", "vertex_count": int(content.eval_region_vertices)},
        },
        "factors": factors,
        "presets": presets,
        "graphs": graphs,
        "native": {"kind": "multilinear", "file": "multilinear.bin", "tensors": tensors},
    }
    if content.heightmap is not None:
        manifest["heightmap"] = content.heightmap
    if decoder.constant_terms:
        manifest["native"]["constant_terms"] = True
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    (out / "MODEL_CARD.md").write_text(content.model_card)
    for f in out.iterdir():
        if f.stat().st_size >= MAX_FILE_BYTES:
            raise ValueError(f"{f} is {f.stat().st_size} bytes (limit {MAX_FILE_BYTES})")
    return manifest
