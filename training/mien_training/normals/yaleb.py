"""The cropped Extended Yale Face Database B on disk: subjects, images and their light directions.

Objective: list a subject's frontal (pose P00) images, read them as float32 (H, W) = (192, 168) arrays in
[0, 1] (grey level / 255; row 0 is the image's top), and turn the light named in each file name into a
unit vector in mien's camera frame: **x to the image's right, y up in the image, z toward the viewer**
(from the face toward the camera).

File names: ``yaleBxx_P00A+035E-20.pgm`` is azimuth +35 deg, elevation -20 deg; ``yaleBxx_P00_Ambient.pgm``
has no point light (``light is None``). Most subjects have 64 point-light images, some miss a few (59-63 in
yaleB11, 12, 13, 15, 16, 17, 18; 1454 in all); the ambient image is 640x480 (uncropped) for yaleB11-24.

Sign convention, measured from the images (``azimuth_sign_check``): **a positive azimuth lights the
image's left half** (the subject's right cheek): over all 23 subjects, every one of the 276 images with
50 <= |azimuth| <= 90 deg and |elevation| <= 20 deg is brighter on the side of the image the sign says
(left for +, right for -), the lit half's mean grey level on average 9.2 times the other's. (With the
lamps behind the face plane, |A| > 90, two of 498 nearly black frames -- mean grey level 1 and 11 -- go
the other way by noise.) A positive elevation lights
the upper half. So the light direction is

    l = (-sin(A) cos(E),  sin(E),  cos(A) cos(E))

(|A| > 90 deg puts the lamp behind the face plane: l_z < 0). The sign cannot be found by photometric
stereo's residual: mirroring every light's x mirrors the recovered normals' x and leaves the fit exactly as
good, so only which side is lit (or a face-shape prior) decides it.

The data's root: ``$MIEN_YALEB_PATH``, else ``../shared/data/yaleb-cropped`` next to the repository.
Research use only; credit as in ``mien_training.normals``.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import REPO_ROOT

__all__ = ["IMAGE_SHAPE", "CITATIONS", "default_yaleb_path", "YaleImage", "list_subjects", "list_images",
           "parse_light_name", "light_direction", "read_pgm", "load_image", "AzimuthSignCheck",
           "azimuth_sign_check"]

IMAGE_SHAPE = (192, 168)
"""(H, W) of every cropped image."""

CITATIONS = (
    'A. S. Georghiades, P. N. Belhumeur, D. J. Kriegman, "From Few to Many: Illumination Cone Models for Face '
    'Recognition under Variable Lighting and Pose", IEEE TPAMI 23(6), 2001',
    'K.-C. Lee, J. Ho, D. Kriegman, "Acquiring Linear Subspaces for Face Recognition under Variable Lighting", '
    'IEEE TPAMI 27(5), 2005',
)

_NAME = re.compile(r"^(yaleB\d\d)_P00(?:A([+-]\d{3})E([+-]\d{2})|_Ambient)\.pgm$")


def default_yaleb_path() -> Path:
    """``$MIEN_YALEB_PATH``, else ``../shared/data/yaleb-cropped`` next to the repository."""
    env = os.environ.get("MIEN_YALEB_PATH")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "data" / "yaleb-cropped"


@dataclass(frozen=True)
class YaleImage:
    """One image: its subject, file, light id (``A+035E-20`` or ``Ambient``), angles in degrees (None for
    the ambient image) and unit light direction (3,) in the camera frame (None for the ambient image)."""

    subject: str
    path: Path
    light_id: str
    azimuth_deg: float | None
    elevation_deg: float | None

    @property
    def light(self) -> np.ndarray | None:
        if self.azimuth_deg is None:
            return None
        return light_direction(self.azimuth_deg, self.elevation_deg)

    @property
    def is_ambient(self) -> bool:
        return self.azimuth_deg is None


def list_subjects(root: Path | None = None) -> list[str]:
    """The subjects (``yaleB01`` ...) under ``root``, sorted."""
    root = Path(root) if root is not None else default_yaleb_path()
    return sorted(p.name for p in root.iterdir() if p.is_dir() and re.fullmatch(r"yaleB\d\d", p.name))


def parse_light_name(name: str) -> tuple[str, float | None, float | None]:
    """(subject, azimuth deg, elevation deg) of a file name; the angles are None for the ambient image.
    Raises ValueError for a name that is not a frontal Yale B image."""
    m = _NAME.match(Path(name).name)
    if not m:
        raise ValueError(f"not a frontal Yale B image name: {name}")
    if m.group(2) is None:
        return m.group(1), None, None
    return m.group(1), float(m.group(2)), float(m.group(3))


def light_direction(azimuth_deg, elevation_deg) -> np.ndarray:
    """Unit light direction(s) (..., 3) in the camera frame: (-sin A cos E, sin E, cos A cos E).
    The minus sign is the measured convention (positive azimuth lights the image's left)."""
    a = np.deg2rad(np.asarray(azimuth_deg, np.float64))
    e = np.deg2rad(np.asarray(elevation_deg, np.float64))
    return np.stack([-np.sin(a) * np.cos(e), np.sin(e), np.cos(a) * np.cos(e)], axis=-1)


def list_images(subject: str, root: Path | None = None, *, include_ambient: bool = False) -> list[YaleImage]:
    """The subject's frontal images, sorted by file name (the ambient image only if asked)."""
    root = Path(root) if root is not None else default_yaleb_path()
    out = []
    for p in sorted((root / subject).glob(f"{subject}_P00*.pgm")):
        s, az, el = parse_light_name(p.name)
        if az is None and not include_ambient:
            continue
        light_id = "Ambient" if az is None else p.stem.split("_P00")[1]
        out.append(YaleImage(subject=s, path=p, light_id=light_id, azimuth_deg=az, elevation_deg=el))
    return out


def read_pgm(path: Path) -> np.ndarray:
    """A binary (P5) 8-bit PGM as uint8 (H, W), row 0 at the top."""
    data = Path(path).read_bytes()
    tokens, pos = [], 0
    while len(tokens) < 4:                                   # magic, width, height, maxval (comments skipped)
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        tokens.append(data[pos:end])
        pos = end
    if tokens[0] != b"P5" or int(tokens[3]) > 255:
        raise ValueError(f"{path}: not an 8-bit binary PGM")
    w, h = int(tokens[1]), int(tokens[2])
    pos += 1                                                 # the single whitespace after maxval
    return np.frombuffer(data[pos:pos + w * h], np.uint8).reshape(h, w)


def load_image(path: Path) -> np.ndarray:
    """The image as float32 (H, W) in [0, 1]."""
    return read_pgm(path).astype(np.float32) / 255.0


@dataclass(frozen=True)
class AzimuthSignCheck:
    """Outcome of ``azimuth_sign_check``: images used, how many are brighter on the image's left when the
    azimuth is positive (and on the right when negative), and the mean lit/unlit half brightness ratio."""

    images: int
    agree_left_for_positive: int
    mean_ratio: float

    @property
    def positive_lights_left(self) -> bool:
        return self.images > 0 and self.agree_left_for_positive == self.images


def azimuth_sign_check(subjects: list[str] | None = None, root: Path | None = None, *,
                       min_abs_azimuth: float = 50.0, max_abs_azimuth: float = 90.0,
                       max_abs_elevation: float = 20.0) -> AzimuthSignCheck:
    """Which half of the image a large azimuth lights: for every image with ``min_abs_azimuth`` <= |A| <=
    ``max_abs_azimuth`` (lamps behind the face plane leave nearly black frames) and |E| <=
    ``max_abs_elevation``, compare the mean grey level of the image's left and right halves. Agreement means
    "left brighter for A > 0, right brighter for A < 0"; ``mean_ratio`` is the mean over images of the mean
    grey level of the half the convention predicts lit over the other half's (< 1 where it disagrees)."""
    root = Path(root) if root is not None else default_yaleb_path()
    subjects = subjects if subjects is not None else list_subjects(root)
    n = agree = 0
    ratios = []
    for s in subjects:
        for im in list_images(s, root):
            a, e = abs(im.azimuth_deg), abs(im.elevation_deg)
            if not (min_abs_azimuth <= a <= max_abs_azimuth) or e > max_abs_elevation:
                continue
            x = read_pgm(im.path).astype(np.float64)
            w = x.shape[1]
            left, right = x[:, : w // 2].mean(), x[:, w - w // 2:].mean()
            lit, unlit = (left, right) if im.azimuth_deg > 0 else (right, left)
            n += 1
            agree += int(lit > unlit)
            ratios.append(lit / max(unlit, 1e-6))
    return AzimuthSignCheck(images=n, agree_left_for_positive=agree, mean_ratio=float(np.mean(ratios)) if ratios else 0.0)
