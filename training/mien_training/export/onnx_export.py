"""ONNX export of the multilinear autoencoder (decoder: codes -> vertices; encoder:
heightmap -> codes), opset 17, dynamic batch axis.

Weights: every float initializer with at least ``FP16_MIN_ELEMENTS`` elements is stored
as float16 and followed by a ``Cast`` to float32 (ONNX Runtime folds the cast at session
creation, so inference runs in float32 on the fp16-rounded weights). The exported
PyTorch modules hold the same fp16-rounded weights (``round_weights_fp16``), so PyTorch,
the ONNX graphs and the native ``multilinear.bin`` all describe one model.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import onnx
import torch
from onnx import TensorProto, helper, numpy_helper
from torch import nn

from ..mae import HeightmapEncoder, MultilinearDecoder

OPSET = 17
FP16_MIN_ELEMENTS = 1024


class _DecoderGraph(nn.Module):
    """Export wrapper: (identity, expression) -> vertices (B, n, 3)."""

    def __init__(self, dec: MultilinearDecoder) -> None:
        super().__init__()
        self.n = dec.n_vertices
        self.r = dec.rank
        self.d_exp = dec.core.shape[2]
        self.constant_terms = dec.constant_terms
        self.register_buffer("mean", dec.mean.detach().clone().reshape(1, -1))
        # core as (d_id, r * d_exp) and basis transposed (r, 3n): two plain MatMuls
        self.register_buffer("core_id", dec.core.detach().permute(1, 0, 2).reshape(dec.core.shape[1], -1).clone())
        self.register_buffer("basis_t", dec.basis.detach().t().contiguous().clone())

    def forward(self, identity: torch.Tensor, expression: torch.Tensor) -> torch.Tensor:
        if self.constant_terms:  # [1, w] in each mode (multilinear_decoder)
            identity = torch.cat([torch.ones_like(identity[:, :1]), identity], dim=1)
            expression = torch.cat([torch.ones_like(expression[:, :1]), expression], dim=1)
        t = torch.matmul(identity, self.core_id).reshape(-1, self.r, self.d_exp)
        lat = torch.matmul(t, expression.unsqueeze(-1)).squeeze(-1)
        x = self.mean + torch.matmul(lat, self.basis_t)
        return x.reshape(-1, self.n, 3)


class _EncoderGraph(nn.Module):
    def __init__(self, enc: HeightmapEncoder) -> None:
        super().__init__()
        self.enc = enc

    def forward(self, heightmap: torch.Tensor):
        return self.enc(heightmap)


def round_weights_fp16(module: nn.Module, *, min_elements: int = FP16_MIN_ELEMENTS) -> nn.Module:
    """In place: round every float parameter/buffer with >= min_elements entries to fp16 precision."""
    with torch.no_grad():
        for name, t in list(module.named_parameters()) + list(module.named_buffers()):
            if t.is_floating_point() and t.numel() >= min_elements and not name.endswith("mean"):
                t.copy_(t.half().float())
    return module


def _to_fp16_initializers(model: onnx.ModelProto, *, min_elements: int = FP16_MIN_ELEMENTS,
                          keep: tuple[str, ...] = ()) -> onnx.ModelProto:
    g = model.graph
    new_inits, casts = [], []
    for init in g.initializer:
        arr = numpy_helper.to_array(init)
        if init.data_type == TensorProto.FLOAT and arr.size >= min_elements and init.name not in keep:
            h = numpy_helper.from_array(arr.astype(np.float16), name=init.name + "_fp16")
            new_inits.append(h)
            casts.append(helper.make_node("Cast", [h.name], [init.name], to=TensorProto.FLOAT,
                                          name=init.name + "_cast"))
        else:
            new_inits.append(init)
    del g.initializer[:]
    g.initializer.extend(new_inits)
    nodes = list(g.node)
    del g.node[:]
    g.node.extend(casts + nodes)
    return model


def _export(module: nn.Module, args: tuple, *, input_names, output_names, dynamic_axes,
            constant_folding: bool = True) -> onnx.ModelProto:
    """Trace ``module`` (legacy exporter, opset ``OPSET``) into an in-memory ONNX model.

    ``constant_folding=False`` keeps every parameter/buffer as its own initializer (ONNX
    Runtime folds the remaining constant subgraphs at session creation); the GAN export
    uses it so that the fp16 initializers are exactly the module's fp16-rounded tensors."""
    buf = io.BytesIO()
    torch.onnx.export(module, args, buf, input_names=input_names, output_names=output_names,
                      dynamic_axes=dynamic_axes, opset_version=OPSET, do_constant_folding=constant_folding,
                      dynamo=False)
    return onnx.load_from_string(buf.getvalue())


def _name_outputs(model: onnx.ModelProto, shapes: dict[str, list]) -> None:
    """Set explicit output shapes (dynamic batch = 'batch') so graph I/O matches the manifest."""
    for vi in list(model.graph.output) + list(model.graph.input):
        if vi.name in shapes:
            dims = vi.type.tensor_type.shape.dim
            want = shapes[vi.name]
            del dims[:]
            for d in want:
                nd = vi.type.tensor_type.shape.dim.add()
                if d == -1:
                    nd.dim_param = "batch"
                else:
                    nd.dim_value = int(d)


def export_decoder(dec: MultilinearDecoder, path: Path, *, fp16: bool = True) -> Path:
    m = _DecoderGraph(dec).eval()
    args = (torch.zeros(2, dec.d_id), torch.zeros(2, dec.d_exp))
    model = _export(m, args, input_names=["identity", "expression"], output_names=["vertices"],
                    dynamic_axes={"identity": {0: "batch"}, "expression": {0: "batch"}, "vertices": {0: "batch"}})
    _name_outputs(model, {"identity": [-1, dec.d_id], "expression": [-1, dec.d_exp],
                          "vertices": [-1, dec.n_vertices, 3]})
    if fp16:
        model = _to_fp16_initializers(model, keep=("mean",))
    model.producer_name = "mien_training"
    onnx.checker.check_model(model)
    onnx.save(model, path)
    return path


def export_encoder(enc: HeightmapEncoder, path: Path, *, resolution: int, fp16: bool = True) -> Path:
    m = _EncoderGraph(enc).eval()
    args = (torch.zeros(2, 1, resolution, resolution),)
    model = _export(m, args, input_names=["heightmap"], output_names=["identity", "expression"],
                    dynamic_axes={"heightmap": {0: "batch"}, "identity": {0: "batch"}, "expression": {0: "batch"}})
    _name_outputs(model, {"heightmap": [-1, 1, resolution, resolution], "identity": [-1, enc.d_id],
                          "expression": [-1, enc.d_exp]})
    if fp16:
        model = _to_fp16_initializers(model)
    model.producer_name = "mien_training"
    onnx.checker.check_model(model)
    onnx.save(model, path)
    return path


def graph_io(path: Path) -> dict:
    """{'inputs': [(name, elem_type, dims)], 'outputs': [...]} of an ONNX file (dims: -1 = dynamic)."""
    model = onnx.load(str(path), load_external_data=False)

    def desc(vi):
        tt = vi.type.tensor_type
        dims = [d.dim_value if d.HasField("dim_value") else -1 for d in tt.shape.dim]
        return vi.name, TensorProto.DataType.Name(tt.elem_type).lower(), dims

    inits = {i.name for i in model.graph.initializer}
    return {"inputs": [desc(v) for v in model.graph.input if v.name not in inits],
            "outputs": [desc(v) for v in model.graph.output]}


def ort_session(path: Path):
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = 2
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
