"""The cached corpus of a ``CorpusConfig``, for every model that trains or evaluates on it.

The corpus cache key (``corpus.build``) hashes the corpus package's sources, so an edit there
invalidates the cache; ``load_cached_corpus`` then reuses the newest complete cache whose
``stats.json`` records the same config instead of rebuilding it (minutes). Kept outside
``corpus/`` so that moving it did not change the key the shipped bundles record.
"""

from __future__ import annotations

import json
from pathlib import Path

from .config import config_to_dict

__all__ = ["load_cached_corpus"]


def load_cached_corpus(cfg):
    """Load the cached corpus of this config. The corpus cache key also hashes the corpus
    source code, so an edit there invalidates it; to avoid a rebuild (minutes) in the middle of
    training/evaluation, a complete cache whose stats.json records the same config is reused
    (the newest one). Returns None if there is none."""
    import os

    from .corpus import build as cb
    from .corpus.ict import load_ict

    if cfg.cache_dir is None:
        return None
    ict = load_ict(path=cfg.ict_path, cache_dir=cfg.cache_dir)
    exact = Path(cfg.cache_dir) / f"corpus-{cb._cache_key(cfg, ict)}"
    if (exact / "stats.json").is_file():
        return cb._load(cfg, exact)
    want = config_to_dict(cfg)
    for k in ("cache_dir", "ict_path"):
        want.pop(k, None)
    cands = []
    for d in Path(cfg.cache_dir).glob("corpus-*"):
        st = d / "stats.json"
        if ".tmp" in d.name or not st.is_file() or not (d / "vertices.npy").is_file():
            continue
        try:
            got = json.loads(st.read_text()).get("config", {})
        except Exception:
            continue
        for k in ("cache_dir", "ict_path"):
            got.pop(k, None)
        if json.dumps(got, sort_keys=True) == json.dumps(want, sort_keys=True):
            cands.append((os.path.getmtime(st), d))
    if not cands:
        return None
    folder = max(cands)[1]
    print(f"[cached_corpus] reusing corpus cache {folder.name} (same config, older corpus source)", flush=True)
    return cb._load(cfg, folder)
