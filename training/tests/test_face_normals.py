"""Face normals (issue 26): light parsing and the camera frame, photometric stereo on a synthetic sphere,
the Table 6.1 metrics on known inputs, and -- where ../shared/data/yaleb-cropped exists -- the azimuth
sign, photometric stereo on one real subject and the split."""

from __future__ import annotations

import numpy as np
import pytest

from mien_training.evaluation.face_normals import ConstantNormal, NormalPrediction, evaluate_estimator
from mien_training.evaluation.normal_metrics import (NO_PREDICTION_DEG, NormalErrorAccumulator, angular_error_deg,
                                                     image_error, summarize)
from mien_training.normals import split
from mien_training.normals.photometric_stereo import PhotometricStereoConfig, photometric_stereo, render_lambertian
from mien_training.normals.yaleb import (azimuth_sign_check, default_yaleb_path, light_direction, list_images,
                                         list_subjects, parse_light_name)

# the light set of a full Yale B subject (64 point lights), as (azimuth, elevation) in degrees
YALE_LIGHTS = [(a, e) for a, e in (
    (0, 0), (0, 20), (0, 45), (0, 90), (0, -20), (0, -35), (5, 10), (5, -10), (10, 0), (10, -20), (15, 20),
    (20, 10), (20, -10), (20, -40), (25, 0), (35, 15), (35, 40), (35, 65), (35, -20), (50, 0), (50, -40),
    (60, 20), (60, -20), (70, 0), (70, 45), (70, -35), (85, 20), (85, -20), (95, 0), (110, 15), (110, 40),
    (110, 65), (110, -20), (120, 0), (130, 20))] + [(-a, e) for a, e in (
    (5, 10), (5, -10), (10, 0), (10, -20), (15, 20), (20, 10), (20, -10), (20, -40), (25, 0), (35, 15),
    (35, 40), (35, 65), (35, -20), (50, 0), (50, -40), (60, 20), (60, -20), (70, 0), (70, 45), (70, -35),
    (85, 20), (85, -20), (95, 0), (110, 15), (110, 40), (110, 65), (110, -20), (120, 0), (130, 20))]


def _data_root():
    root = default_yaleb_path()
    if not (root / "yaleB01").is_dir():
        pytest.skip("../shared/data/yaleb-cropped not found")
    return root


def _sphere(size: int = 64):
    """Unit normals (H, W, 3) of a sphere filling the image, camera frame (row 0 = top: y up), and its mask."""
    c = (np.arange(size) + 0.5) / size * 2 - 1
    x = c[None, :].repeat(size, 0)
    y = -c[:, None].repeat(size, 1)                     # rows grow downward, y up
    r2 = x ** 2 + y ** 2
    inside = r2 < 0.95 ** 2
    z = np.sqrt(np.clip(1 - r2, 0, None))
    n = np.stack([x, y, z], -1)
    n[~inside] = (0, 0, 1)
    return n, inside


# --- lights and the camera frame -------------------------------------------------------------------------

def test_light_names_parse_into_the_camera_frame():
    assert parse_light_name("yaleB07_P00A+035E-20.pgm") == ("yaleB07", 35.0, -20.0)
    assert parse_light_name("yaleB07_P00_Ambient.pgm") == ("yaleB07", None, None)
    with pytest.raises(ValueError):
        parse_light_name("yaleB07_P01A+035E-20.pgm")
    np.testing.assert_allclose(light_direction(0, 0), (0, 0, 1), atol=1e-12)      # at the camera
    np.testing.assert_allclose(light_direction(0, 90), (0, 1, 0), atol=1e-12)     # straight above: +y
    np.testing.assert_allclose(light_direction(90, 0), (-1, 0, 0), atol=1e-12)    # +azimuth: image left, -x
    np.testing.assert_allclose(light_direction(-90, 0), (1, 0, 0), atol=1e-12)
    ls = light_direction(*np.array(YALE_LIGHTS, float).T)
    np.testing.assert_allclose(np.linalg.norm(ls, axis=1), 1.0)
    assert (ls[np.array(YALE_LIGHTS)[:, 1] < 0, 1] < 0).all()                     # negative elevation: below


# --- photometric stereo on a synthetic sphere ------------------------------------------------------------

def test_photometric_stereo_recovers_a_lambertian_sphere_under_the_yale_lights():
    n, inside = _sphere()
    albedo = np.where(inside, 0.6, 0.0)
    L = light_direction(*np.array(YALE_LIGHTS, float).T)
    images = np.clip(render_lambertian(n, albedo, L), 0, 1)
    res = photometric_stereo(images, L, config=PhotometricStereoConfig(calibrate_gains=False))
    lit = inside & (res.lights_used >= 8)
    assert lit.sum() > 0.8 * inside.sum()
    err = angular_error_deg(res.normals, n)[lit]
    assert err.max() < 1.0, err.max()
    np.testing.assert_allclose(res.albedo[lit], 0.6, atol=0.01)
    assert res.residual[lit].max() < 1e-3
    # unequal lamps: the gain calibration finds them (relative to their median) and the normals stay right
    g = np.random.default_rng(0).uniform(0.7, 1.3, len(L))
    res = photometric_stereo(np.clip(g[:, None, None] * images, 0, 1), L)
    err = angular_error_deg(res.normals, n)[lit]
    assert np.median(err) < 1.0 and np.percentile(err, 95) < 2.0, (np.median(err), np.percentile(err, 95))
    ratio = res.gains / g                                        # gains are found up to one common scale
    assert np.median(np.abs(ratio / np.median(ratio) - 1)) < 0.06      # (measured 0.037)


# --- the metrics -------------------------------------------------------------------------------------------

def test_metrics_on_known_inputs():
    n, inside = _sphere(32)
    assert image_error(n, n, inside).mean_deg == pytest.approx(0.0, abs=1e-5)
    # every normal turned by exactly 30 deg (about an axis perpendicular to it)
    perp = np.cross(n, np.array([1.0, 0.3, 0.2]))
    perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
    def turned(deg):
        return np.cos(np.radians(deg)) * n + np.sin(np.radians(deg)) * perp

    np.testing.assert_allclose(angular_error_deg(turned(30), n)[inside], 30.0, atol=1e-6)
    np.testing.assert_allclose(angular_error_deg(3.0 * turned(30), n)[inside], 30.0, atol=1e-6)   # scale-free
    assert image_error(turned(30), n, inside).mean_deg == pytest.approx(30.0)
    k = int(inside.sum())
    assert image_error(turned(29.5), n, inside).under == (0, 0, k)
    assert image_error(turned(30.5), n, inside).under == (0, 0, 0)
    assert image_error(turned(24.5), n, inside).under == (0, k, k)
    # thresholds are strict; per-image means aggregate as mean +- std, percentages pool pixels
    t = np.zeros((1, 4, 3)); t[..., 2] = 1
    ang = np.radians([10.0, 21.0, 24.0, 40.0])
    p = np.stack([np.sin(ang), np.zeros(4), np.cos(ang)], -1)[None]
    acc = NormalErrorAccumulator()
    acc.add(p, t, np.ones((1, 4), bool))
    acc.add(t, t, np.array([[True, True, False, False]]))
    m = acc.result()
    assert m.images == 2 and m.pixels == 6
    assert m.mean_deg == pytest.approx((23.75 + 0.0) / 2) and m.std_deg == pytest.approx(11.875)
    np.testing.assert_allclose(m.percent_under, (100 * 3 / 6, 100 * 5 / 6, 100 * 5 / 6))
    assert summarize(acc.errors) == m


def test_a_missing_prediction_counts_as_ninety_degrees():
    t = np.zeros((2, 2, 3)); t[..., 2] = 1
    p = t.copy()
    p[0, 0] = 0.0
    p[0, 1] = np.nan
    err = angular_error_deg(p, t, pred_mask=np.array([[True, True], [True, False]]))
    np.testing.assert_allclose(err, [[NO_PREDICTION_DEG, NO_PREDICTION_DEG], [0.0, NO_PREDICTION_DEG]])


# --- the real data -----------------------------------------------------------------------------------------

def test_the_split_is_by_subject_and_covers_the_release():
    assert not set(split.TRAIN_SUBJECTS) & set(split.VALIDATION_SUBJECTS)
    assert len(split.VALIDATION_SUBJECTS) == 6 and len(split.TRAIN_SUBJECTS) == 17
    assert sorted(split.TRAIN_SUBJECTS + split.VALIDATION_SUBJECTS) == list(split.ALL_SUBJECTS)
    root = default_yaleb_path()
    if (root / "yaleB01").is_dir():
        assert tuple(list_subjects(root)) == split.ALL_SUBJECTS


def test_a_positive_azimuth_lights_the_image_left():
    root = _data_root()
    check = azimuth_sign_check(["yaleB01", "yaleB10", "yaleB20"], root)
    assert check.images >= 30
    assert check.positive_lights_left, check
    assert check.mean_ratio > 3.0


def test_photometric_stereo_on_a_real_subject_points_the_face_outward(tmp_path):
    from mien_training.normals.dataset import YaleNormalsDataset

    root = _data_root()
    ds = YaleNormalsDataset(("yaleB01",), root=root)          # cached under training/runs/normals/yaleb_ps
    assert len(ds) == len(list_images("yaleB01", root)) == 64
    item = ds[0]
    assert item.image.shape == (192, 168) and item.image.dtype == np.float32 and 0 <= item.image.min() <= item.image.max() <= 1
    n, m = item.normals, item.mask
    assert n.shape == (192, 168, 3) and m.dtype == bool and m.mean() > 0.6
    np.testing.assert_allclose(np.linalg.norm(n[m], axis=-1), 1.0, atol=1e-3)
    assert np.median(n[m, 2]) > 0.7                               # mostly toward the camera
    W = n.shape[1]
    left, right = n[:, : W // 4][m[:, : W // 4]], n[:, -W // 4:][m[:, -W // 4:]]
    assert np.median(left[:, 0]) < -0.3 and np.median(right[:, 0]) > 0.3   # cheeks turn away from the middle
    flank_l, flank_r = n[85:110, 66:78][m[85:110, 66:78]], n[85:110, 90:102][m[85:110, 90:102]]
    assert np.median(flank_l[:, 0]) < -0.2 and np.median(flank_r[:, 0]) > 0.2  # the nose stands out of the face
    chin = n[160:185, 60:108][m[160:185, 60:108]]
    assert np.median(chin[:, 1]) < 0                              # under the mouth the face turns down (y up)
    gt = ds.ground_truth("yaleB01")
    assert 255 * np.mean(gt.residual[m]) < 15.0
    # the ground truth fed to the evaluation: a constant-normal estimator on this one subject's images
    metrics = evaluate_estimator(ConstantNormal(), ds)
    assert metrics.images == 64 and 15 < metrics.mean_deg < 50
    perfect = evaluate_estimator(_Oracle(gt.normals), ds)
    assert perfect.mean_deg < 1e-3 and perfect.percent_under[0] == 100.0


class _Oracle:
    name = "oracle"

    def __init__(self, normals):
        self.normals = normals

    def __call__(self, image):
        return NormalPrediction(normals=self.normals, mask=None)
