"""The face-normal network side of issue 26: network, losses, augmentation, renders, crop, export."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from mien_training.normals.network import CrossModalNet, NetworkConfig
from mien_training.normals.real_pairs import CropBox, crop_resample
from mien_training.normals.synthetic import face_crop_box, rotation_ypr
from mien_training.normals.train import _augment, cosine_loss

ROOT = Path(__file__).resolve().parents[2]
SMALL = NetworkConfig(resolution=64, widths=(8, 8, 16, 16, 32))


def _unit(shape, seed=0):
    n = torch.randn(*shape, generator=torch.Generator().manual_seed(seed))
    return n / n.norm(dim=1, keepdim=True)


@pytest.mark.parametrize("mode", ["deactivable", "standard", "none"])
def test_every_pass_gives_unit_normals_and_images_in_range(mode):
    net = CrossModalNet(NetworkConfig(resolution=64, widths=SMALL.widths, skip_mode=mode)).eval()
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        n, logit = net.image_to_normal(x)
        n2, _ = net.normal_to_normal(_unit((2, 3, 64, 64)))
        im = net.image_to_image(x)
    assert n.shape == (2, 3, 64, 64) and logit.shape == (2, 1, 64, 64)
    assert torch.allclose(n.norm(dim=1), torch.ones(2, 64, 64), atol=1e-4)
    assert torch.allclose(n2.norm(dim=1), torch.ones(2, 64, 64), atol=1e-4)
    assert im.min() >= 0 and im.max() <= 1


def test_deactivable_skips_are_off_in_the_normal_pass_and_on_in_the_image_pass():
    """Normal→normal never touches the image encoder; image→normal does reach D_N through the skips
    (changing only the encoder's stem, whose feature is a skip, changes the output)."""
    torch.manual_seed(0)
    net = CrossModalNet(SMALL)
    n_hat, _ = net.normal_to_normal(_unit((2, 3, 64, 64)))
    n_hat.sum().backward()
    assert all(p.grad is None for p in net.enc_image.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.enc_normal.stem.parameters())
    net.zero_grad()
    x = torch.rand(2, 3, 64, 64)
    n_i, _ = net.image_to_normal(x)
    (n_i[:, 2].sum()).backward()
    stem_grad = sum(float(p.grad.abs().sum()) for p in net.enc_image.stem.parameters() if p.grad is not None)
    assert stem_grad > 0


def test_standard_skips_link_the_normal_encoder_to_the_normal_decoder():
    net = CrossModalNet(NetworkConfig(resolution=64, widths=SMALL.widths, skip_mode="standard")).eval()
    n = _unit((1, 3, 64, 64))
    with torch.no_grad():
        skips, z = net.enc_normal(n)
        a = net.dec_normal(z, skips)
        b = net.dec_normal(z, [s * 0 for s in skips])
    assert not torch.allclose(a, b)


def test_cosine_loss_is_eq_6_1_over_the_mask():
    n = _unit((1, 3, 8, 8))
    m = torch.ones(1, 1, 8, 8)
    assert float(cosine_loss(n, n, m)) == pytest.approx(0.0, abs=1e-6)
    assert float(cosine_loss(-n, n, m)) == pytest.approx(2.0, abs=1e-6)
    m2 = torch.zeros(1, 1, 8, 8)
    m2[..., :4] = 1
    bad = n.clone()
    bad[..., 4:] = -bad[..., 4:]           # wrong only outside the mask
    assert float(cosine_loss(bad, n, m2)) == pytest.approx(0.0, abs=1e-6)


def test_a_flip_mirrors_the_image_and_negates_the_normals_x():
    img = torch.rand(1, 3, 8, 8)
    n = _unit((1, 3, 8, 8))
    m = torch.ones(1, 1, 8, 8)
    i2, n2, m2 = _augment(img.clone(), n.clone(), m.clone(), np.random.default_rng(0), flip_p=1.0, jitter=0,
                          photometric=False)
    assert torch.allclose(i2, img.flip(-1))
    assert torch.allclose(n2[:, 0], -n.flip(-1)[:, 0]) and torch.allclose(n2[:, 1:], n.flip(-1)[:, 1:])


def test_the_crop_rule_and_its_resampling():
    left, top, side = face_crop_box(np.array([[10.0, 20.0], [50.0, 40.0]]), scale=1.1)
    assert side == pytest.approx(44.0) and left + side / 2 == pytest.approx(30.0) and top + side / 2 == pytest.approx(30.0)
    a = np.random.default_rng(0).random((16, 16))
    assert np.allclose(crop_resample(a, CropBox(0.0, 0.0, 16.0), 16), a)
    assert np.allclose(crop_resample(a, CropBox(0.0, 0.0, 16.0), 16, order=0), a)
    out = crop_resample(a, CropBox(-8.0, 0.0, 16.0), 16)
    assert np.all(out[:, :7] == 0)            # outside the picture reads 0


def test_rotation_ypr_turns_the_face_to_its_left_for_a_positive_yaw():
    r = rotation_ypr(30, 0, 0)
    assert np.allclose(r @ r.T, np.eye(3)) and np.linalg.det(r) == pytest.approx(1)
    assert (r @ np.array([0, 0, 1.0]))[0] > 0.4


def test_the_landmark_mapping_lies_on_the_template():
    path = ROOT / "assets" / "models" / "face-normals" / "mediapipe_landmarks.json"
    m = json.loads(path.read_text())
    entries = m["landmarks"]
    assert [e["index"] for e in entries] == list(range(468))
    verts = [e["vertex"] for e in entries]
    assert max(verts) < 9409 and len(set(verts)) > 440
    err = np.array([e["median_error_mm"] for e in entries])
    assert np.median(err) < 2.5 and err.max() < 6.0


def _ict_present() -> bool:
    from mien_training.config import CorpusConfig

    return Path(CorpusConfig().ict_path).exists()


def test_a_frontal_render_has_normals_in_the_camera_frame():
    """x to the image's right, y up, z toward the viewer: on a frontal face the left half of the
    image has normals with negative x, the forehead (top) positive y, all positive z on average."""
    if not _ict_present():
        pytest.skip("../shared/data/ict-facekit not found")
    from mien_training.normals.synthetic import SyntheticRenderer, SyntheticSettings

    r = SyntheticRenderer(settings=SyntheticSettings(resolution=64, hair_probability=0, jpeg_probability=0,
                                                     crop_jitter=0))
    p = r.render(np.random.default_rng(0), identity_id=int(r.train_ids[0]), weights=np.zeros(len(r._names)),
                 pose_deg=(0, 0, 0))
    n, m = p.normals, p.mask
    assert m.mean() > 0.3
    assert np.allclose(np.linalg.norm(n[m], axis=1), 1, atol=1e-3)
    assert np.all(n[~m] == 0)
    left, right = n[:, :24][m[:, :24]], n[:, 40:][m[:, 40:]]
    assert left[:, 0].mean() < -0.15 and right[:, 0].mean() > 0.15
    top = n[:12][m[:12]]
    assert top[:, 1].mean() > 0.1
    assert n[m][:, 2].mean() > 0.5
    assert p.image.min() >= 0 and p.image.max() <= 1
    assert p.vertex_visible.mean() > 0.3


def test_the_exported_graph_matches_pytorch(tmp_path):
    from mien_training.export.face_normals_bundle import export_face_normals, parity

    torch.manual_seed(0)
    net = CrossModalNet(SMALL).eval()
    path = export_face_normals(net, tmp_path / "n.onnx")
    assert parity(net, path) < 0.5
    import onnx

    model = onnx.load(str(path))
    assert any(i.data_type == onnx.TensorProto.FLOAT16 for i in model.graph.initializer)


def _yale_and_mediapipe() -> bool:
    from mien_training.landmarks.mediapipe_onnx import mediapipe_dir
    from mien_training.normals.yaleb import default_yaleb_path

    return default_yaleb_path().is_dir() and (mediapipe_dir() / "face_landmark.onnx").exists()


def test_the_coarse_face_fits_a_yale_b_photo():
    """The landmark-fitted coarse face lies on the photo's landmarks and its normals are those of a
    face (far better than the constant normal's ~39° on these photos)."""
    if not _yale_and_mediapipe() or not _ict_present():
        pytest.skip("../shared data (Yale B, ICT) or third_party/mediapipe (scripts/setup.sh) not found")
    from mien_training.evaluation.face_normals import CoarseFaceNormal
    from mien_training.evaluation.normal_metrics import angular_error_deg
    from mien_training.normals.dataset import YaleNormalsDataset

    item = next(i for i in (YaleNormalsDataset(("yaleB01",))[k] for k in range(64)) if i.light_id == "A+000E+00")
    est = CoarseFaceNormal()
    lm = est.landmarks.run_tight_crop(item.image)
    face = est.fitter.fit(lm.points)
    assert face.rms_px < 6.0
    pred = est(item.image)
    assert pred.mask[item.mask].mean() > 0.9
    err = angular_error_deg(pred.normals, item.normals, pred_mask=pred.mask)[item.mask]
    assert err.mean() < 25.0
