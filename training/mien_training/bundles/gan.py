"""The GAN bundle (docs/bundle-format.md, format v1, ``kind: "gan"``) as its readers see it.

What a GAN bundle holds (``FACTORS``, ``BUNDLE_FILES``, the factors' descriptions, the template record
``GanTemplate``) and reading one back: ``read_gan_manifest`` (manifest + decoder path) and
``load_bundle_generator`` (the shipped generator rebuilt as a PyTorch module from ``decoder.onnx``, for
evaluation and re-export when the training checkpoint is not at hand). Units: mm; codes float32.
Written by ``mien_training.export.gan_bundle``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import numpy_helper
from torch import nn

from ..gan.config import FACTORS as GAN_FACTORS
from ..gan.config import GeneratorConfig
from ..gan.generator import Generator

__all__ = ["FACTORS", "BUNDLE_FILES", "FACTOR_DESCRIPTIONS", "GanTemplate", "read_gan_manifest", "BundleGenerator",
           "load_bundle_generator"]

#: the decoder graph's inputs: the generator's latent factors, in the order their codes are concatenated
FACTORS = GAN_FACTORS
#: the files of a GAN bundle folder
BUNDLE_FILES = ("manifest.json", "MODEL_CARD.md", "template.obj", "decoder.onnx")

FACTOR_DESCRIPTIONS = {
    "identity": "identity latent of the generator (who the face is); prior N(0, I)",
    "expression": "emotion code: 7 fixed label codes, one per emotion (the 'emotion' presets); prior N(0, I)",
    "viseme": "viseme code: 15 fixed label codes, silence + 14 visemes (the 'viseme' presets); prior N(0, I)",
    "noise": "unlabelled noise input of the generator (variation the labels do not explain); prior N(0, I)",
}


@dataclass(frozen=True, kw_only=True)
class GanTemplate:
    """The bundle's reference mesh: positions (n, 3) mm, triangles (m, 3), one UV per vertex,
    68 landmark vertex indices, evaluation region = vertices ``0..eval_vertex_count-1``."""

    positions: np.ndarray
    triangles: np.ndarray
    uvs: np.ndarray
    landmarks: np.ndarray
    eval_vertex_count: int
    source: str = ""

    @property
    def vertex_count(self) -> int:
        return int(self.positions.shape[0])


def read_gan_manifest(bundle: Path) -> tuple[dict, Path]:
    """(manifest, decoder.onnx path) of a GAN bundle folder; ``ValueError`` for a missing or damaged
    manifest, another kind of bundle, or no decoder graph (the file itself is not opened)."""
    try:
        man = json.loads((bundle / "manifest.json").read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{bundle}/manifest.json: cannot be read ({e})") from e
    if not isinstance(man, dict) or man.get("kind") != "gan":
        raise ValueError(f"{bundle}: kind {man.get('kind') if isinstance(man, dict) else None!r} is not gan")
    try:
        decoder = bundle / man["graphs"]["decoder"]["file"]
        man["factors"]
    except (KeyError, TypeError) as e:
        raise ValueError(f"{bundle}/manifest.json: no decoder graph or factors ({e!r})") from e
    if not decoder.is_file():
        raise ValueError(f"{bundle}: decoder {decoder.name} is missing")
    return man, decoder


@dataclass(frozen=True, kw_only=True)
class BundleGenerator:
    """The generator a GAN bundle ships, as a PyTorch module, with what the bundle says about it."""

    generator: nn.Module                          # mien_training.gan.generator.Generator, eval mode, float32
    priors: dict[str, tuple[np.ndarray, np.ndarray]]   # factor -> (mean, std) of the manifest
    presets: list[dict]                           # the manifest's presets (name, group, factor, code, description)
    manifest: dict


def load_bundle_generator(bundle: Path) -> BundleGenerator:
    """Rebuild the generator of a GAN bundle (``kind: gan``) from its ``decoder.onnx``.

    The graph ``write_gan_bundle`` writes is z = concat(factors) -> Gemm -> LeakyRelu -> Gemm -> Mul(scale)
    -> Reshape -> Add(reference); its initializers (float16 behind a Cast, or float32) are read back into a
    :class:`~mien_training.gan.generator.Generator` in float32, so the module computes what ONNX Runtime
    computes (up to summation order). For a shipped model whose training checkpoint is not at hand.
    Raises ``ValueError`` for a bundle that is not such a graph."""
    man, path = read_gan_manifest(bundle)
    try:
        factors = {f["name"]: f for f in man["factors"]}
    except (KeyError, TypeError) as e:
        raise ValueError(f"{bundle}/manifest.json: malformed factors ({e!r})") from e
    if tuple(factors) != FACTORS:
        raise ValueError(f"{bundle}: factors {list(factors)} are not {list(FACTORS)}")
    try:
        model = onnx.load(str(path))
    except Exception as e:  # noqa: BLE001 - protobuf's DecodeError and friends: a damaged file
        raise ValueError(f"{path}: not a readable ONNX model ({type(e).__name__}: {e})") from e
    inits = {i.name: numpy_helper.to_array(i) for i in model.graph.initializer}
    consts = {}
    for node in model.graph.node:
        if node.op_type == "Constant":
            for a in node.attribute:
                if a.name == "value":
                    consts[node.output[0]] = numpy_helper.to_array(a.t)
    produced = {o: n for n in model.graph.node for o in n.output}

    def value(name: str) -> np.ndarray:
        """An initializer, through the Cast that follows an fp16 one, as float32."""
        if name in inits:
            return inits[name].astype(np.float32)
        n = produced.get(name)
        if n is not None and n.op_type == "Cast" and n.input[0] in inits:
            return inits[n.input[0]].astype(np.float32)
        if name in consts:
            return consts[name].astype(np.float32)
        raise ValueError(f"{path}: {name} is not a constant of the graph")

    ops = [n for n in model.graph.node if n.op_type in ("Gemm", "LeakyRelu", "Mul", "Add")]
    gemms = [n for n in ops if n.op_type == "Gemm"]
    leaky = [n for n in ops if n.op_type == "LeakyRelu"]
    muls = [n for n in ops if n.op_type == "Mul"]
    adds = [n for n in ops if n.op_type == "Add" and n.output[0] == "vertices"]
    if len(gemms) != 2 or len(leaky) != 1 or len(muls) != 1 or len(adds) != 1:
        raise ValueError(f"{path}: not the two-layer generator graph of write_gan_bundle")
    for g in gemms:
        attrs = {a.name: onnx.helper.get_attribute_value(a) for a in g.attribute}
        if attrs.get("transB", 0) != 1 or attrs.get("alpha", 1.0) != 1.0 or attrs.get("beta", 1.0) != 1.0:
            raise ValueError(f"{path}: unexpected Gemm attributes {attrs}")
    w1, b1 = value(gemms[0].input[1]), value(gemms[0].input[2])
    w2, b2 = value(gemms[1].input[1]), value(gemms[1].input[2])
    slope = float(onnx.helper.get_attribute_value(next(a for a in leaky[0].attribute if a.name == "alpha")))
    scale_in = [i for i in muls[0].input if i != gemms[1].output[0]]
    scale = value(scale_in[0]).reshape(-1)
    ref_name = [i for i in adds[0].input if i in inits]
    if len(scale) != 1 or len(ref_name) != 1:
        raise ValueError(f"{path}: no scalar displacement scale or reference mesh")
    ref = value(ref_name[0]).reshape(-1, 3)
    dims = tuple((f, int(factors[f]["dim"])) for f in FACTORS)
    cfg = GeneratorConfig(factor_dims=dims, hidden=int(w1.shape[0]), leaky_slope=round(slope, 6),
                          displacement_scale_mm=float(scale[0]))
    if w1.shape[1] != sum(d for _, d in dims) or w2.shape != (3 * len(ref), w1.shape[0]):
        raise ValueError(f"{path}: weight shapes {w1.shape} / {w2.shape} do not fit {dims} and {len(ref)} vertices")
    gen = Generator(reference=ref, config=cfg)
    with torch.no_grad():
        for t, v in ((gen.fc1.weight, w1), (gen.fc1.bias, b1), (gen.fc2.weight, w2), (gen.fc2.bias, b2)):
            t.copy_(torch.from_numpy(np.ascontiguousarray(v)))
    priors = {f: (np.asarray(factors[f]["prior"]["mean"], np.float64), np.asarray(factors[f]["prior"]["std"], np.float64))
              for f in FACTORS}
    return BundleGenerator(generator=gen.eval(), priors=priors, presets=list(man.get("presets", [])), manifest=man)
