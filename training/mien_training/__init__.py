"""mien_training: the Python side of mien.

Corpus synthesis from the ICT Face Model (``mien_training.corpus``), the encoder's heightmap
(``mien_training.heightmap``, see docs/heightmap.md) and its scan-like augmentation
(``mien_training.augment``), the multilinear autoencoder (``mien_training.mae``: model,
losses, training, evaluation), classic baselines (``mien_training.baselines``: HOSVD, HOOI,
linear 3DMM), the GAN (``mien_training.gan``), evaluation metrics (``mien_training.evaluation``)
and bundle export (``mien_training.export``).

Units are millimetres everywhere; the model frame is +y up, +z out of the face.
"""

from pathlib import Path

__all__ = ["REPO_ROOT", "TRAINING_ROOT", "DEFAULT_CACHE_DIR", "default_ict_path"]

TRAINING_ROOT = Path(__file__).resolve().parents[1]
REPO_ROOT = TRAINING_ROOT.parent
DEFAULT_CACHE_DIR = TRAINING_ROOT / ".cache"


def default_ict_path() -> Path:
    """Where the packed ICT Face Model lives in this workspace (``../shared`` of the repo).

    Override with the ``MIEN_ICT_PATH`` environment variable (a folder holding
    ``ict_facekit_shapes.npz`` or an original ICT-FaceKit ``FaceXModel/`` folder).
    """
    import os

    env = os.environ.get("MIEN_ICT_PATH")
    if env:
        return Path(env)
    return REPO_ROOT.parent / "shared" / "data" / "ict-facekit"
