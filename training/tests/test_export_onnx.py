"""ONNX export of the MAE matches PyTorch; the committed bundle is consistent (docs/bundle-format.md)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

TRAINING = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(TRAINING))

from mien_training.export.onnx_export import (export_decoder, export_encoder, graph_io, ort_session,  # noqa: E402
                                              round_weights_fp16)
from mien_training.mae import HeightmapEncoder, MultilinearDecoder  # noqa: E402

BUNDLE = TRAINING.parent / "assets" / "models" / "ict-mae"
FIXTURE = TRAINING / "tests" / "fixtures" / "mae_reference.json"
torch.set_num_threads(2)


def tiny_decoder(n=50, d_id=4, d_exp=3, rank=16, seed=0):
    g = torch.Generator().manual_seed(seed)
    dec = MultilinearDecoder(n_vertices=n, d_id=d_id, d_exp=d_exp, rank=rank)
    with torch.no_grad():
        dec.mean.copy_(torch.randn(3 * n, generator=g) * 50)
        dec.basis.copy_(torch.randn(3 * n, rank, generator=g) * 0.1)
        dec.core.copy_(torch.randn(rank, d_id, d_exp, generator=g))
    return dec


def test_decoder_onnx_matches_pytorch(tmp_path):
    import onnx
    dec = round_weights_fp16(tiny_decoder())
    p = export_decoder(dec, tmp_path / "decoder.onnx")
    io = graph_io(p)
    assert io["inputs"] == [("identity", "float", [-1, 4]), ("expression", "float", [-1, 3])]
    assert io["outputs"] == [("vertices", "float", [-1, 50, 3])]
    m = onnx.load(str(p))
    assert m.opset_import[0].version >= 17
    assert any(i.data_type == onnx.TensorProto.FLOAT16 for i in m.graph.initializer)
    assert any(n.op_type == "Cast" for n in m.graph.node)
    s = ort_session(p)
    for b in (1, 5):
        wi, we = torch.randn(b, 4), torch.randn(b, 3)
        y = s.run(None, {"identity": wi.numpy(), "expression": we.numpy()})[0]
        with torch.no_grad():
            ref = dec(wi, we).numpy()
        assert y.shape == (b, 50, 3)
        np.testing.assert_allclose(y, ref, atol=1e-3)


def test_encoder_onnx_matches_pytorch(tmp_path):
    torch.manual_seed(0)
    enc = HeightmapEncoder(d_id=4, d_exp=3, width=4, hidden=16, input_pool=2)
    with torch.no_grad():  # non-trivial BN statistics
        for mod in enc.modules():
            if isinstance(mod, torch.nn.BatchNorm2d):
                mod.running_mean.uniform_(-0.1, 0.1); mod.running_var.uniform_(0.5, 1.5); mod.weight.uniform_(0.5, 1.5)
    enc.eval()
    round_weights_fp16(enc, min_elements=1)
    p = export_encoder(enc, tmp_path / "encoder.onnx", resolution=32)
    io = graph_io(p)
    assert io["inputs"] == [("heightmap", "float", [-1, 1, 32, 32])]
    assert [o[0] for o in io["outputs"]] == ["identity", "expression"]
    s = ort_session(p)
    x = torch.rand(3, 1, 32, 32)
    oi, oe = s.run(None, {"heightmap": x.numpy()})
    with torch.no_grad():
        ri, re = enc(x)
    np.testing.assert_allclose(oi, ri.numpy(), atol=2e-2)
    np.testing.assert_allclose(oe, re.numpy(), atol=2e-2)


# ------------------------------ the committed bundle ------------------------------------
needs_bundle = pytest.mark.skipif(not (BUNDLE / "manifest.json").is_file(), reason=f"no bundle at {BUNDLE}")
KINDS = {"ict-mae": "multilinear_autoencoder", "ict-linear": "linear"}


@pytest.mark.parametrize("bundle_id", list(KINDS))
def test_bundle_manifest_consistent_with_onnx_and_native(bundle_id):
    from mien_training.bundles.native import read_native

    bundle = TRAINING.parent / "assets" / "models" / bundle_id
    man = json.loads((bundle / "manifest.json").read_text())
    assert man["format"] == "mien-bundle" and man["format_version"] == 1 and man["units"] == "mm"
    assert man["id"] == bundle.name and man["kind"] == KINDS[bundle_id]
    dims = {}
    for f in man["factors"]:
        mu, sd = np.asarray(f["prior"]["mean"]), np.asarray(f["prior"]["std"])
        assert f["dim"] > 0 and mu.shape == sd.shape == (f["dim"],)
        assert np.all(np.isfinite(mu)) and np.all(np.isfinite(sd)) and np.all(sd > 0)
        dims[f["name"]] = f["dim"]
    assert list(dims) == ["identity", "expression"]
    for p in man["presets"]:
        assert p["factor"] in dims and len(p["code"]) == dims[p["factor"]] and np.all(np.isfinite(p["code"]))
    groups = {p["group"] for p in man["presets"]}
    assert {"emotion", "viseme", "arkit"} <= groups
    names = {p["name"] for p in man["presets"]}
    assert {"neutral", "anger", "disgust", "fear", "happiness", "sadness", "surprise"} <= names
    n = man["template"]["vertex_count"]
    for gname, g in man["graphs"].items():
        io = graph_io(bundle / g["file"])
        want_in = [(e["name"], "float", e["shape"]) for e in g["inputs"]]
        want_out = [(e["name"], "float", e["shape"]) for e in g["outputs"]]
        assert io["inputs"] == want_in, gname
        assert io["outputs"] == want_out, gname
    dec = man["graphs"]["decoder"]
    assert [(e["name"], e["shape"]) for e in dec["inputs"]] == [(k, [-1, d]) for k, d in dims.items()]
    assert dec["outputs"][0]["shape"] == [-1, n, 3]
    if "encoder" in man["graphs"]:
        assert [e["name"] for e in man["graphs"]["encoder"]["outputs"]] == list(dims)
        hm = man["heightmap"]
        assert man["graphs"]["encoder"]["inputs"][0]["shape"] == [-1, 1, hm["resolution"], hm["resolution"]]
    # the expression code is the ARKit weights: named, and an ARKit preset is its unit at weight 1
    exp = man["factors"][1]
    assert len(exp["component_names"]) == exp["dim"] == 53
    for p in man["presets"]:
        if p["group"] == "arkit":
            j = exp["component_names"].index(p["name"])
            assert p["code"][j] == 1.0 and sum(p["code"]) == (2.0 if p["name"] == "mouthClose" else 1.0)
    assert np.all(np.asarray(next(p for p in man["presets"] if p["name"] == "neutral")["code"]) == 0)
    assert np.all(np.asarray(exp["prior"]["mean"]) == 0)
    # template
    obj = (bundle / man["template"]["mesh"]).read_text().splitlines()
    nv = sum(1 for ln in obj if ln.startswith("v "))
    nvt = sum(1 for ln in obj if ln.startswith("vt "))
    nf = sum(1 for ln in obj if ln.startswith("f "))
    assert nv == nvt == n and nf == man["template"]["triangle_count"]
    assert len(man["template"]["landmarks"]) == 68 and all(0 <= i < n for i in man["template"]["landmarks"])
    assert 0 < man["template"]["evaluation_region"]["vertex_count"] <= n
    # native tensors
    nat = man["native"]
    assert nat["constant_terms"] is True
    t = nat["tensors"]
    r = t["basis"]["shape"][1]
    assert t["mean"]["shape"] == [3 * n] and t["basis"]["shape"] == [3 * n, r]
    assert t["core"]["shape"] == [r, 1 + dims["identity"], 1 + dims["expression"]]
    tensors = read_native(bundle)
    assert tensors.basis.shape == (3 * n, r) and np.all(np.isfinite(tensors.basis))
    for f in bundle.iterdir():
        assert f.stat().st_size < 32 * 1024 * 1024, f.name
    assert (bundle / "MODEL_CARD.md").is_file()


@needs_bundle
@pytest.mark.skipif(not FIXTURE.is_file(), reason="no mae_reference.json fixture")
def test_reference_fixture_matches_native_and_onnx():
    from mien_training.bundles.native import read_native

    ref = json.loads(FIXTURE.read_text())
    nat = read_native(BUNDLE)
    idx = np.asarray(ref["vertex_indices"])
    s = ort_session(BUNDLE / "decoder.onnx")
    for case in ref["cases"]:
        wi, we = np.asarray(case["identity"]), np.asarray(case["expression"])
        ai, ae = (np.r_[1.0, wi], np.r_[1.0, we]) if nat.constant_terms else (wi, we)
        x = (nat.mean + nat.basis @ np.einsum("rie,i,e->r", nat.core, ai, ae)).reshape(-1, 3)
        np.testing.assert_allclose(x[idx], np.asarray(case["vertices"]), atol=1e-4)
        assert abs(x.sum() - case["checksum_sum"]) < 1e-3 * x.size ** 0.5
        y = s.run(None, {"identity": wi[None].astype(np.float32), "expression": we[None].astype(np.float32)})[0][0]
        assert np.abs(y[idx] - np.asarray(case["vertices"])).max() < 1e-3
