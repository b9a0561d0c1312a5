"""Reconstruction of sparse data (thesis §5.4.5, Table 5.2, eq. 5.13).

Objective: fit a model to p 3D key points of a held-out face,
    argmin_u  sum_i |v_i(z(u)) - v_i|^2 + lambda |u|^2,   z = prior mean + prior std * u,
with Adam (Kingma & Ba 2015) from a random prior sample, then measure the RMSE of the whole
decoded evaluation-region surface against the ground truth (vertex to vertex, same
topology): sqrt(mean_v |x_v - x*_v|^2) per face, averaged over the faces. The regulariser is
on normalized codes (prior-std units, ``FaceModel.to_raw``), so lambda is comparable across
models; every factor of the model (the GAN's noise included) is fitted and regularised.

Targets here: the 68 landmarks of ``manifest.json`` ``template.landmarks`` (thesis: 85
hand-placed ones) of the held-out test identities' strong expressions (apex emotions and
visemes; thesis: CoMA's 12 extreme expressions).

Shapes/units: key points (B, p, 3) mm, RMSE mm.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from .face_models import FaceModel

__all__ = ["LandmarkFitConfig", "fit_landmarks", "landmark_reconstruction"]


@dataclass(frozen=True, kw_only=True)
class LandmarkFitConfig:
    steps: int = 300
    lr: float = 0.05
    seed: int = 0
    batch: int = 128


def fit_landmarks(model: FaceModel, targets: torch.Tensor, landmarks: torch.Tensor, *, reg: float,
                  config: LandmarkFitConfig, generator: torch.Generator) -> dict[str, torch.Tensor]:
    """Raw codes fitted to ``targets`` (B, p, 3) mm at vertex ids ``landmarks`` (p,)."""
    b = len(targets)
    u = {k: torch.randn(b, d, generator=generator).requires_grad_(True) for k, d in model.factor_dims.items()}
    opt = torch.optim.Adam(list(u.values()), lr=config.lr)
    for step in range(config.steps):
        for gr in opt.param_groups:          # cosine decay to 1% for a converged end point
            gr["lr"] = config.lr * (0.01 + 0.99 * 0.5 * (1 + np.cos(np.pi * step / config.steps)))
        pred = model.decode(model.to_raw(u), vertices=landmarks)
        data = ((pred - targets) ** 2).sum(dim=(1, 2))
        prior = sum((v ** 2).sum(1) for v in u.values())
        loss = (data + reg * prior).sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return {k: v.detach() for k, v in model.to_raw(u).items()}


def landmark_reconstruction(model: FaceModel, faces: np.ndarray, *, landmarks: np.ndarray, region: int,
                            reg: float, config: LandmarkFitConfig) -> dict:
    """Fit every face of ``faces`` (B, n, 3) mm from its landmarks; RMSE over the region."""
    t0 = time.time()
    g = torch.Generator().manual_seed(config.seed)
    lm = torch.as_tensor(np.asarray(landmarks), dtype=torch.long)
    rmse, lm_rmse = [], []
    for s in range(0, len(faces), config.batch):
        gt = torch.as_tensor(np.asarray(faces[s:s + config.batch], np.float32))
        codes = fit_landmarks(model, gt[:, lm], lm, reg=reg, config=config, generator=g)
        with torch.no_grad():
            rec = model.decode(codes)
        err2 = ((rec[:, :region] - gt[:, :region]) ** 2).sum(-1)
        rmse.append(err2.mean(1).sqrt().numpy())
        lm_rmse.append(((rec[:, lm] - gt[:, lm]) ** 2).sum(-1).mean(1).sqrt().numpy())
    r = np.concatenate(rmse)
    return {"rmse_mm": float(r.mean()), "median_rmse_mm": float(np.median(r)),
            "landmark_rmse_mm": float(np.concatenate(lm_rmse).mean()), "faces": int(len(r)), "reg": reg,
            "steps": config.steps, "lr": config.lr, "seconds": time.time() - t0}
