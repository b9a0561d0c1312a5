"""Scanner frames: the axis conventions and length units a raw scan is written in.

Three frames are involved (all right-handed, lengths in mm unless said otherwise):

* **model frame** -- ICT millimetres minus the template centroid: +x the face's left, +y up, +z out of
  the face (the bundle template's frame);
* **camera frame** -- the depth camera's optical frame (OpenCV convention): origin at the centre of
  projection, +x right in the image, +y down in the image, +z along the viewing direction;
* **scan frame** -- what the scanner writes: ``x_scan_mm = axes @ x_cam + translation_mm``, then divided by
  ``mm_per_unit`` of ``unit`` in the file.

A head facing the camera has its model +z along camera -z and its model +y along camera -y
(``MODEL_TO_CAMERA``). The presets cover the conventions of issue 25: y up or y down, the face looking
along +z or -z, z up (turntables), and a tilted world frame with its origin away from the camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["UNITS_MM", "MODEL_TO_CAMERA", "ScannerFrame", "FRAME_PRESETS", "frame_preset", "axis_angle",
           "is_rotation"]

UNITS_MM: dict[str, float] = {"m": 1000.0, "cm": 10.0, "mm": 1.0}
"""Millimetres per unit of each scan unit."""

MODEL_TO_CAMERA = np.diag([1.0, -1.0, -1.0])
"""Rotation of a frontal head's model axes into camera axes (model +y up -> camera -y, +z -> -z)."""


def axis_angle(axis, angle_deg: float) -> np.ndarray:
    """Rotation matrix (3, 3) of ``angle_deg`` degrees about ``axis`` (Rodrigues; right-hand rule)."""
    a = np.asarray(axis, np.float64)
    a = a / np.linalg.norm(a)
    th = np.radians(angle_deg)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * (k @ k)


def is_rotation(m: np.ndarray, tol: float = 1e-9) -> bool:
    """True for a proper rotation (orthonormal, determinant +1)."""
    m = np.asarray(m, np.float64)
    return bool(np.allclose(m @ m.T, np.eye(3), atol=tol) and abs(np.linalg.det(m) - 1.0) < tol)


@dataclass(frozen=True, kw_only=True)
class ScannerFrame:
    """A scan frame: ``x_scan_mm = axes @ x_cam + translation_mm``; the file holds ``x_scan_mm / mm_per_unit``.

    ``name`` says the convention (e.g. ``y_up_face_plus_z``); ``unit`` is one of ``UNITS_MM``.
    """

    name: str
    axes: np.ndarray = field(default_factory=lambda: np.eye(3))          # (3, 3) proper rotation
    translation_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    unit: str = "mm"

    def __post_init__(self):
        if self.unit not in UNITS_MM:
            raise ValueError(f"unit must be one of {sorted(UNITS_MM)}, not {self.unit!r}")
        if not is_rotation(self.axes, 1e-6):
            raise ValueError(f"frame {self.name!r}: axes are not a proper rotation")

    @property
    def mm_per_unit(self) -> float:
        return UNITS_MM[self.unit]

    def camera_to_scan_mm(self, x_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (..., 3) mm -> scan-frame points (..., 3) mm."""
        return np.asarray(x_cam, np.float64) @ np.asarray(self.axes).T + np.asarray(self.translation_mm)

    def to_file_units(self, x_scan_mm: np.ndarray) -> np.ndarray:
        """Scan-frame mm -> the numbers written in the file (scan unit)."""
        return np.asarray(x_scan_mm, np.float64) / self.mm_per_unit

    def with_unit(self, unit: str) -> "ScannerFrame":
        return ScannerFrame(name=self.name, axes=self.axes, translation_mm=self.translation_mm, unit=unit)


_Z_UP = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])   # x_scan = x_cam, y_scan = z_cam, z_scan = -y_cam

FRAME_PRESETS: dict[str, np.ndarray] = {
    "camera_y_down_face_minus_z": np.eye(3),              # OpenCV camera: y down, the face looks along -z
    "y_up_face_plus_z": np.diag([1.0, -1.0, -1.0]),        # OpenGL camera: y up, the face looks along +z
    "y_up_face_minus_z": np.diag([-1.0, -1.0, 1.0]),       # y up, the face looks along -z
    "y_down_face_plus_z": np.diag([-1.0, 1.0, -1.0]),      # y down, the face looks along +z
    "z_up_face_minus_y": _Z_UP,                            # turntable / Blender: z up, the face looks along -y
}
"""Axes (camera -> scan) of each named convention; ``tilted`` is built by ``frame_preset``."""


def frame_preset(name: str, *, unit: str = "mm", rng: np.random.Generator | None = None,
                 head_distance_mm: float = 600.0) -> ScannerFrame:
    """The named frame. Frames other than the camera's put the origin near the head (a scanner's world
    frame: ``translation_mm`` cancels most of the camera distance, with a random offset); ``tilted``
    is ``y_up_face_plus_z`` rotated 15-35 degrees about a random axis, origin offset up to 150 mm."""
    rng = np.random.default_rng(0) if rng is None else rng
    if name == "tilted":
        axis = rng.normal(size=3)
        axes = axis_angle(axis, float(rng.uniform(15, 35))) @ FRAME_PRESETS["y_up_face_plus_z"]
        t = -axes @ np.array([0.0, 0.0, head_distance_mm]) + rng.uniform(-150, 150, 3)
        return ScannerFrame(name=name, axes=axes, translation_mm=t, unit=unit)
    if name not in FRAME_PRESETS:
        raise ValueError(f"unknown frame {name!r}: one of {sorted(FRAME_PRESETS) + ['tilted']}")
    axes = FRAME_PRESETS[name]
    if name.startswith("camera"):
        t = np.zeros(3)
    else:
        t = -axes @ np.array([0.0, 0.0, head_distance_mm]) + rng.uniform(-40, 40, 3)
    return ScannerFrame(name=name, axes=axes, translation_mm=t, unit=unit)
