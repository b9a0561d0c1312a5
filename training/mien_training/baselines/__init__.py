"""Classic baselines of thesis 3.4.4 on the complete identity x expression tensor.

* ``fit_hosvd(tensor, rank_id=65, rank_exp=20, rank_vertex=256)`` -> ``TuckerResult``
  (``.model``: a :class:`MultilinearModel` x = mean + U (C x2 w_id x3 w_exp); training codes
  ``w_id_train`` (I, 65), ``w_exp_train`` (25, 20)). The MAE decoder's initialisation.
* ``fit_hooi(...)``: same ranks, refined by higher-order orthogonal iteration.
* ``fit_linear_from_tensor(tensor, rank_id=65, rank_exp=20)`` -> ``LinearResult``
  (``.model``: a :class:`LinearModel`, identity PCA + expression-delta PCA).

Every model has ``decode(w_id, w_exp) -> (B, n, 3)`` mm, ``fit(vertices, *, vertex_count,
reg_weight, n_iter, init_w_id, init_w_exp, identity_groups) -> FitResult`` (alternating
least squares with the Tikhonov prior of eq. 3.11), priors ``prior_id`` / ``prior_exp`` and
``reduced(vertex_count)`` (used by the fitter). A learned MAE decoder can be wrapped as
``MultilinearModel(mean=..., core=M (3n, d_id, d_exp), basis=None, prior_id=..., prior_exp=...)``
to reuse the same fitting and metrics.

``python -m mien_training.baselines.report`` fits all three on the full corpus and prints
reconstruction / generalisation / specificity figures (see training/reports/corpus.md).
"""

from .fitting import FitResult, Prior, Reduced, fit_alternating
from .hooi import fit_hooi
from .hosvd import TuckerResult, fit_hosvd
from .linear import LinearModel, LinearResult, fit_linear, fit_linear_from_tensor
from .multilinear import MultilinearModel

__all__ = ["MultilinearModel", "LinearModel", "TuckerResult", "LinearResult", "FitResult", "Prior", "Reduced",
           "fit_hosvd", "fit_hooi", "fit_linear", "fit_linear_from_tensor", "fit_alternating"]
