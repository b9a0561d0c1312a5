"""Evaluation metrics of thesis 3.4.3 (all distances in mm over the evaluation region).

* ``generalization(model, vertices=, eval_vertex_count=, reg_weight=, init_w_id=, init_w_exp=)``
  -> median per-vertex error of iterative fits to held-out meshes.
* ``specificity(model, training_vertices=, eval_vertex_count=, prior_id=, prior_exp=)`` with
  ``code_prior(codes, labels=)`` (per-label medoid correction).
* ``decoupling``: ``fit_shared_identity``, ``transfer_expressions``,
  ``ground_truth_transfer_error`` (synthetic ground truth) and
  ``expression_transfer_accuracy(model, ..., classify=callable)`` for the external classifier.

``model`` is any object with ``fit`` / ``decode`` / ``prior_id`` / ``prior_exp`` as in
``mien_training.baselines`` (wrap a learned decoder as ``baselines.MultilinearModel``).
"""

from .decoupling import (TransferResult, expression_transfer_accuracy, fit_shared_identity,
                         ground_truth_transfer_error, transfer_expressions)
from .generalization import GeneralizationResult, generalization, per_vertex_error
from .specificity import SpecificityResult, code_prior, medoid, nearest_mean_distance, specificity

__all__ = ["generalization", "GeneralizationResult", "per_vertex_error", "specificity", "SpecificityResult",
           "code_prior", "medoid", "nearest_mean_distance", "fit_shared_identity", "transfer_expressions",
           "ground_truth_transfer_error", "TransferResult", "expression_transfer_accuracy"]
