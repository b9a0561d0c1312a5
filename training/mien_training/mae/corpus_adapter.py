"""What the MAE training/evaluation needs from the face corpus, and where it comes from.

``load_mae_data`` calls ``mien_training.corpus.build_corpus`` (the corpus engineer's module)
when it is importable and adapts its result into ``MaeData``. If that module is not there,
it falls back to a small built-in synthesis from the ICT Face Model (``_fallback``): same
recipe family (ICT identity weights ~ N(0, 1); 25 labelled expressions = neutral + 6
emotions x 4 intensities; unlabelled random ARKit combinations), documented in the report.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[3]
ICT_DIR = REPO.parent / "shared" / "data" / "ict-facekit"

EMOTIONS = ["neutral", "anger", "disgust", "fear", "happiness", "sadness", "surprise"]
INTENSITIES = [0.25, 0.5, 0.75, 1.0]


@dataclass
class MaeData:
    source: str                      # "mien_training.corpus" or "fallback"
    template_vertices: np.ndarray    # (n, 3) mm (neutral mean face of the ICT model)
    triangles: np.ndarray            # (T, 3) int
    uvs: np.ndarray                  # (n, 2) one vt per vertex
    landmarks: np.ndarray            # (68,) vertex indices
    eval_vertices: int               # evaluation region = vertices 0..eval_vertices-1
    vertices: np.ndarray             # (N, n, 3) float32 mm
    identity: np.ndarray             # (N,) int identity index (global)
    expression: np.ndarray           # (N,) int expression label, -1 = unlabelled
    split: np.ndarray                # (N,) str: "train" | "val" | "test"
    expression_names: list[str]      # names of the labelled expressions (index = label)
    emotion: np.ndarray              # (N,) int in 0..6 (EMOTIONS) or -1
    tensor: np.ndarray               # (n_id_train, n_exp, n, 3) complete tensor of training identities
    tensor_identities: np.ndarray    # (n_id_train,) identity index of each tensor row
    arkit_names: list[str] = field(default_factory=list)
    arkit_units: np.ndarray | None = None   # (53, n, 3) mm: ICT expression mode at weight 1 (offset)
    visemes: dict[str, dict[str, float]] = field(default_factory=dict)
    ict_weights: dict[str, np.ndarray] = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    # optional clutter geometry for augmentation: head/neck vertices of each sample and the
    # triangles (indices into concat(vertices[i], extra_vertices[i])) that use them
    extra_vertices: np.ndarray | None = None
    extra_triangles: np.ndarray | None = None
    tensor_expression: np.ndarray | None = None   # (N,) index on the tensor's expression axis, -1 if none
    identity_label: np.ndarray | None = None      # (N,) identity label for the latent loss (-1 = none)
    heightmap_spec: object | None = None          # the corpus' HeightmapSpec (None: models.heightmap_pool default)
    pool_renderer: object | None = None           # callable(idx, copies, spec, aug, seed, log) -> uint16 pool
    emotion_class: np.ndarray | None = None       # (N,) 0..6 emotion of the sample at any intensity, -1 if none
    intensity: np.ndarray | None = None           # (N,) emotion intensity in (0, 1] (0 for neutral / none)

    def __post_init__(self) -> None:
        if self.tensor_expression is None:
            self.tensor_expression = self.expression.copy()
        if self.identity_label is None:
            self.identity_label = self.identity.copy()

    def render_pool(self, idx, *, copies: int, spec, aug, seed: int, log=None) -> np.ndarray:
        """(len(idx), copies, R, R) uint16 heightmaps: copy 0 clean, the others augmented."""
        if self.pool_renderer is not None:
            return self.pool_renderer(idx, copies=copies, spec=spec, aug=aug, seed=seed, log=log)
        from .heightmap_pool import build_pool
        return build_pool(self.vertices, self.triangles, np.asarray(idx), copies=copies, spec=spec, aug=aug,
                          seed=seed, extra_vertices=self.extra_vertices, extra_tris=self.extra_triangles, log=log)


def shared_available() -> bool:
    return (ICT_DIR / "ict_facekit_shapes.npz").exists()


# ---------------------------------------------------------------------------------------------
# fallback synthesis
EMOTION_RECIPES: dict[str, dict[str, float]] = {
    "anger": {"browDown_L": 1.0, "browDown_R": 1.0, "eyeSquint_L": 0.5, "eyeSquint_R": 0.5, "noseSneer_L": 0.4,
              "noseSneer_R": 0.4, "mouthPress_L": 0.6, "mouthPress_R": 0.6, "mouthFrown_L": 0.3, "mouthFrown_R": 0.3},
    "disgust": {"noseSneer_L": 1.0, "noseSneer_R": 1.0, "mouthUpperUp_L": 0.8, "mouthUpperUp_R": 0.8, "browDown_L": 0.5,
                "browDown_R": 0.5, "cheekSquint_L": 0.5, "cheekSquint_R": 0.5, "mouthFrown_L": 0.3, "mouthFrown_R": 0.3},
    "fear": {"browInnerUp_L": 1.0, "browInnerUp_R": 1.0, "browOuterUp_L": 0.4, "browOuterUp_R": 0.4, "eyeWide_L": 0.8,
             "eyeWide_R": 0.8, "mouthStretch_L": 0.7, "mouthStretch_R": 0.7, "jawOpen": 0.2},
    "happiness": {"mouthSmile_L": 1.0, "mouthSmile_R": 1.0, "cheekSquint_L": 0.6, "cheekSquint_R": 0.6, "eyeSquint_L": 0.4,
                  "eyeSquint_R": 0.4, "jawOpen": 0.15, "mouthUpperUp_L": 0.2, "mouthUpperUp_R": 0.2},
    "sadness": {"browInnerUp_L": 0.9, "browInnerUp_R": 0.9, "mouthFrown_L": 0.9, "mouthFrown_R": 0.9, "mouthShrugLower": 0.5,
                "eyeBlink_L": 0.2, "eyeBlink_R": 0.2, "mouthPress_L": 0.2, "mouthPress_R": 0.2},
    "surprise": {"browInnerUp_L": 1.0, "browInnerUp_R": 1.0, "browOuterUp_L": 1.0, "browOuterUp_R": 1.0, "eyeWide_L": 1.0,
                 "eyeWide_R": 1.0, "jawOpen": 0.6, "mouthFunnel": 0.2},
}

VISEMES: dict[str, dict[str, float]] = {
    "viseme_sil": {},
    "viseme_PP": {"mouthClose": 0.6, "mouthPress_L": 0.5, "mouthPress_R": 0.5, "jawOpen": 0.1},
    "viseme_FF": {"mouthRollLower": 0.7, "mouthUpperUp_L": 0.3, "mouthUpperUp_R": 0.3, "jawOpen": 0.1},
    "viseme_TH": {"jawOpen": 0.25, "mouthLowerDown_L": 0.3, "mouthLowerDown_R": 0.3},
    "viseme_DD": {"jawOpen": 0.3, "mouthStretch_L": 0.2, "mouthStretch_R": 0.2},
    "viseme_kk": {"jawOpen": 0.35, "mouthStretch_L": 0.3, "mouthStretch_R": 0.3},
    "viseme_CH": {"mouthFunnel": 0.6, "jawOpen": 0.2, "mouthShrugUpper": 0.3},
    "viseme_SS": {"mouthStretch_L": 0.5, "mouthStretch_R": 0.5, "jawOpen": 0.1},
    "viseme_nn": {"jawOpen": 0.2, "mouthClose": 0.2},
    "viseme_RR": {"mouthPucker": 0.4, "mouthFunnel": 0.3, "jawOpen": 0.2},
    "viseme_aa": {"jawOpen": 0.7, "mouthLowerDown_L": 0.3, "mouthLowerDown_R": 0.3},
    "viseme_E": {"jawOpen": 0.4, "mouthStretch_L": 0.4, "mouthStretch_R": 0.4},
    "viseme_I": {"jawOpen": 0.25, "mouthSmile_L": 0.4, "mouthSmile_R": 0.4},
    "viseme_O": {"jawOpen": 0.5, "mouthFunnel": 0.6, "mouthPucker": 0.3},
    "viseme_U": {"mouthPucker": 0.9, "mouthFunnel": 0.3, "jawOpen": 0.15},
}


def read_obj(path: Path, n_keep: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles (fan-split polygons) whose vertices are all < n_keep, and one uv per vertex."""
    vt, faces, fvt = [], [], []
    for line in open(path):
        if line.startswith("vt "):
            vt.append([float(x) for x in line.split()[1:3]])
        elif line.startswith("f "):
            parts = [p.split("/") for p in line.split()[1:]]
            vi = [int(p[0]) - 1 for p in parts]
            ti = [int(p[1]) - 1 if len(p) > 1 and p[1] else -1 for p in parts]
            for k in range(1, len(vi) - 1):
                faces.append([vi[0], vi[k], vi[k + 1]])
                fvt.append([ti[0], ti[k], ti[k + 1]])
    faces = np.asarray(faces, np.int64)
    fvt = np.asarray(fvt, np.int64)
    vt = np.asarray(vt, np.float64)
    uv = np.zeros((n_keep, 2))
    seen = np.zeros(n_keep, bool)
    keep = (faces < n_keep).all(1)
    for f, t in zip(faces[keep], fvt[keep]):
        for a, b in zip(f, t):
            if not seen[a] and b >= 0:
                uv[a] = vt[b]
                seen[a] = True
    return faces[keep], uv, seen


def _fallback(*, seed: int = 0, n_identities: int = 100, n_test: int = 10, n_val: int = 5,
              n_unlabelled_per_id: int = 16) -> MaeData:
    d = np.load(ICT_DIR / "ict_facekit_shapes.npz")
    n = 9409
    neutral = d["neutral"][:n].astype(np.float64) * 10.0
    idm = (d["identity"][:, :n].astype(np.float64) * 10.0) - neutral[None]
    exm = (d["expression"][:, :n].astype(np.float64) * 10.0) - neutral[None]
    names = [str(x) for x in d["expression_names"]]
    ix = {nm: i for i, nm in enumerate(names)}
    tris, uv, _ = read_obj(ICT_DIR / "generic_neutral_mesh.obj", n)
    n_ext = 11248  # head and neck: vertices 9409..11247
    tris_ext, _, _ = read_obj(ICT_DIR / "generic_neutral_mesh.obj", n_ext)
    tris_ext = tris_ext[(tris_ext >= n).any(1)]
    neutral_x = d["neutral"][n:n_ext].astype(np.float64) * 10.0
    idm_x = d["identity"][:, n:n_ext].astype(np.float64) * 10.0 - neutral_x[None]
    exm_x = d["expression"][:, n:n_ext].astype(np.float64) * 10.0 - neutral_x[None]
    vi = json.load(open(ICT_DIR / "vertex_indices.json"))
    lms = np.asarray(vi["idx_to_landmark_verts"], np.int64)
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n_identities, idm.shape[0]))

    def recipe_weights(rec: dict[str, float], t: float = 1.0) -> np.ndarray:
        w = np.zeros(len(names))
        for k, v in rec.items():
            w[ix[k]] = v * t
        return w

    exp_w, exp_names, exp_emotion = [np.zeros(len(names))], ["neutral"], [0]
    for e_i, emo in enumerate(EMOTIONS[1:], start=1):
        for t in INTENSITIES:
            exp_w.append(recipe_weights(EMOTION_RECIPES[emo], t))
            exp_names.append(f"{emo}_{int(t * 100)}")
            exp_emotion.append(e_i)
    exp_w = np.stack(exp_w)  # (25, 53)
    perm = rng.permutation(n_identities)
    split_of = np.empty(n_identities, object)
    split_of[:] = "train"
    split_of[perm[:n_test]] = "test"
    split_of[perm[n_test:n_test + n_val]] = "val"
    id_off = np.einsum("ik,kvc->ivc", a, idm)  # (n_id, n, 3)
    V, I, E, S, EM, W, EC, IN = [], [], [], [], [], [], [], []
    for i in range(n_identities):
        for e in range(len(exp_w)):
            V.append(neutral + id_off[i] + np.einsum("k,kvc->vc", exp_w[e], exm))
            I.append(i); E.append(e); S.append(split_of[i]); EM.append(exp_emotion[e] if exp_w[e].max() >= 0.999 or e == 0 else -1)
            W.append(exp_w[e]); EC.append(exp_emotion[e]); IN.append(0.0 if e == 0 else INTENSITIES[(e - 1) % 4])
        for _ in range(n_unlabelled_per_id):
            w = np.zeros(len(names))
            k = rng.choice(len(names), size=rng.integers(2, 7), replace=False)
            w[k] = rng.uniform(0.2, 1.0, size=k.size)
            V.append(neutral + id_off[i] + np.einsum("k,kvc->vc", w, exm))
            I.append(i); E.append(-1); S.append(split_of[i]); EM.append(-1); W.append(w); EC.append(-1); IN.append(0.0)
    V = np.asarray(V, np.float32)
    W_arr = np.asarray(W)
    X = (neutral_x[None] + np.einsum("sk,kvc->svc", a[np.asarray(I)], idm_x)
         + np.einsum("sk,kvc->svc", W_arr, exm_x)).astype(np.float32)
    I = np.asarray(I); E = np.asarray(E); S = np.asarray(S).astype(str); EM = np.asarray(EM)
    train_ids = np.sort(np.nonzero(split_of == "train")[0])
    tensor = np.zeros((len(train_ids), len(exp_w), n, 3), np.float32)
    for r, i in enumerate(train_ids):
        sel = np.nonzero((I == i) & (E >= 0))[0]
        tensor[r, E[sel]] = V[sel]
    return MaeData(
        source="fallback", template_vertices=neutral.astype(np.float32), triangles=tris, uvs=uv, landmarks=lms,
        eval_vertices=6706, vertices=V, identity=I, expression=E, split=S, expression_names=exp_names,
        emotion=EM, tensor=tensor, tensor_identities=train_ids, arkit_names=names,
        arkit_units=exm.astype(np.float32), visemes=VISEMES,
        ict_weights={"identity": a.astype(np.float32), "expression_of_sample": np.asarray(W, np.float32)},
        settings={"seed": seed, "n_identities": n_identities, "n_test": n_test, "n_val": n_val,
                  "n_unlabelled_per_id": n_unlabelled_per_id, "intensities": INTENSITIES,
                  "emotion_recipes": EMOTION_RECIPES},
        extra_vertices=X, extra_triangles=tris_ext, emotion_class=np.asarray(EC), intensity=np.asarray(IN),
    )


def load_mae_data(*, prefer_corpus: bool = True, small: bool = False, **fallback_kwargs) -> MaeData:
    if not shared_available():
        raise FileNotFoundError(f"ICT-FaceKit data not found at {ICT_DIR}")
    if prefer_corpus:
        try:
            from mien_training.corpus import build_corpus  # noqa: F401
        except Exception:  # corpus module not landed / broken: use the fallback
            pass
        else:
            return _adapt_corpus(small=small)[0]
    if small:
        fallback_kwargs = {"n_identities": 12, "n_test": 2, "n_val": 2, "n_unlabelled_per_id": 2, **fallback_kwargs}
    return _fallback(**fallback_kwargs)


def _adapt_corpus(*, small: bool = False) -> MaeData:
    """MaeData view of ``mien_training.corpus.build_corpus`` (no copy of the vertices)."""
    from mien_training.config import CorpusConfig
    from mien_training.corpus import build_corpus

    cfg = CorpusConfig.small() if small else CorpusConfig()
    c = _load_cached_corpus(cfg) or build_corpus(config=cfg)
    tpl = c.template
    n_t = c.tensor_expression_count
    lab = np.asarray(c.expression_label)
    tensor_exp = np.where((lab >= 0) & (lab < n_t), lab, -1)
    emo = np.asarray(c.emotion).astype(np.int64)
    inten = np.asarray(c.intensity).astype(np.float64) / 4.0
    apex = np.where((emo == 0) | ((emo > 0) & (np.asarray(c.intensity) == 4)), emo, -1)
    try:
        from mien_training.heightmap import DEFAULT_HEIGHTMAP_SPEC as cs
        from .heightmap_pool import HeightmapSpec as MaeSpec
        spec = MaeSpec(resolution=cs.resolution, center_mm=tuple(cs.center_mm), extent_mm=cs.extent_mm,
                       z_near_mm=cs.z_near_mm, z_far_mm=cs.z_far_mm)
    except Exception:  # pragma: no cover
        spec = None
    renderer = None
    try:
        from mien_training import augment as _aug  # noqa: F401
        renderer = _corpus_pool_renderer(c)
    except Exception:
        renderer = None
    visemes = {}
    try:
        from mien_training.corpus import VISEME_NAMES, VISEME_RECIPES
        visemes = {v: dict(VISEME_RECIPES[v]) for v in VISEME_NAMES}
    except Exception:
        pass
    return MaeData(
        source="mien_training.corpus", template_vertices=np.asarray(tpl.positions, np.float32),
        triangles=np.asarray(tpl.triangles, np.int64), uvs=np.asarray(tpl.uvs, np.float64),
        landmarks=np.asarray(tpl.landmarks, np.int64), eval_vertices=int(tpl.eval_vertex_count),
        vertices=c.vertices, identity=np.asarray(c.identity_id, np.int64), expression=lab.astype(np.int64),
        split=np.asarray(c.split).astype(str), expression_names=list(c.expression_names), emotion=apex,
        tensor=c.tensor, tensor_identities=np.asarray(c.tensor_identity_ids, np.int64),
        arkit_names=list(c.arkit_names), arkit_units=c.arkit_units, visemes=visemes,
        ict_weights={"identity": np.asarray(c.identity_weights), "expression_of_sample": np.asarray(c.expression_weights)},
        settings={"corpus_config": _cfg_dict(cfg), "stats_keys": sorted(c.stats)[:20]},
        tensor_expression=tensor_exp, identity_label=np.asarray(c.identity_id, np.int64), heightmap_spec=spec,
        pool_renderer=renderer, emotion_class=emo, intensity=inten,
    ), c


def _load_cached_corpus(cfg):
    """Load the cached corpus of this config. The corpus cache key also hashes the corpus
    source code, so an edit there invalidates it; to avoid a rebuild (minutes) in the middle of
    training/evaluation, a complete cache whose stats.json records the same config is reused
    (the newest one). Returns None if there is none."""
    import os
    from mien_training.config import config_to_dict
    from mien_training.corpus import build as cb
    from mien_training.corpus.ict import load_ict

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
    print(f"[corpus_adapter] reusing corpus cache {folder.name} (same config, older corpus source)", flush=True)
    return cb._load(cfg, folder)


def _cfg_dict(cfg) -> dict:
    try:
        from mien_training.config import config_to_dict
        return config_to_dict(cfg)
    except Exception:
        return {}


def _corpus_pool_renderer(c):
    """Pool renderer on the corpus engineer's heightmap.py / augment.py (their AugmentConfig())."""
    from mien_training.augment import augmented_heightmap
    from mien_training.config import AugmentConfig as CAug
    from mien_training.config import HeightmapSpec as CSpec
    from mien_training.heightmap import render_heightmap

    tris = np.asarray(c.template.triangles, np.int64)

    def render(idx, *, copies, spec, aug, seed, log=None):
        cs = CSpec(resolution=spec.resolution, center_mm=tuple(spec.center_mm), extent_mm=spec.extent_mm,
                   z_near_mm=spec.z_near_mm, z_far_mm=spec.z_far_mm)
        ca = CAug()
        rng = np.random.default_rng(seed)
        r = spec.resolution
        out = np.zeros((len(idx), copies, r, r), np.uint16)
        for k, i in enumerate(idx):
            v = np.asarray(c.vertices[i], np.float64)
            for j in range(copies):
                if j == 0:
                    h = render_heightmap(v, tris, spec=cs)
                else:
                    h, _ = augmented_heightmap(v, tris, spec=cs, rng=rng, config=ca)
                out[k, j] = np.round(np.clip(h, 0, 1) * 65535.0).astype(np.uint16)
            if log is not None and k % 1000 == 0:
                log(f"pool {k}/{len(idx)}")
        return out

    return render
