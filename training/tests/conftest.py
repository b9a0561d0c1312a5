"""Shared fixtures. Tests that need the ICT Face Model (../shared of the repository root, or
$MIEN_ICT_PATH) skip with a clear message where it is absent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mien_training import DEFAULT_CACHE_DIR, default_ict_path

FIXTURES = Path(__file__).resolve().parent / "fixtures"


def _ict_dir() -> Path | None:
    p = default_ict_path()
    if (p / "ict_facekit_shapes.npz").is_file() or (p / "FaceXModel").is_dir() or (p / "identity000.obj").is_file():
        return p
    return None


@pytest.fixture(scope="session")
def ict_path() -> Path:
    """Folder of the ICT Face Model; skips the test where ../shared (or $MIEN_ICT_PATH) is absent."""
    p = _ict_dir()
    if p is None:
        pytest.skip(f"ICT Face Model not found at {default_ict_path()} (the workspace's ../shared/data/ict-facekit; "
                    "set MIEN_ICT_PATH to a folder with ict_facekit_shapes.npz or FaceXModel/ to run this test)")
    return p


@pytest.fixture(scope="session")
def ict(ict_path):
    from mien_training.corpus.ict import load_ict

    return load_ict(path=ict_path)


@pytest.fixture(scope="session")
def small_config(ict_path):
    from mien_training.config import CorpusConfig

    # cached under training/.cache: the key includes the corpus sources, so edits rebuild it
    return CorpusConfig.small(ict_path=ict_path, cache_dir=DEFAULT_CACHE_DIR)


@pytest.fixture(scope="session")
def small_corpus(small_config):
    from mien_training.corpus import build_corpus

    return build_corpus(config=small_config)


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
