"""Fork a GAN run: start a new run from another run's checkpoint with other settings (e.g. an ablation).

A fork continues the source's full training state (generator, critic, pair critic, both Adam
optimisers with their moments, the random-number generator, the step counter) under the new run's
config. What the new config no longer has is dropped: with the ``no_expression_classifier`` ablation
the critic has no expression branch, so the source critic's ``critic.branches.expression.*`` and
``critic.linear.expression.*`` parameters and their Adam moments are left out and every other critic
parameter keeps its own moments. A fork cannot *add* parameters (a head, a pair critic the source
did not train): that would be a new model, not a continuation, and :class:`ForkError` says so.

Why: the late-fork ablation (README, "ablations of the shipped recipe") removes one loss term for the
last part of a long run and compares the result with the same run continued unchanged, at the same
step and from the same random state, instead of retraining every ablation for hours from step 0.

Input: ``source`` a :func:`gan.checkpoint.load_checkpoint` payload; ``critic`` the new run's critic
(its parameters in ``named_parameters`` order, which is the order of the Adam state's indices).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import nn

__all__ = ["ForkError", "fork_critic_state"]


class ForkError(ValueError):
    """The source checkpoint cannot be continued under the new run's config."""


def fork_critic_state(*, source_state: Mapping[str, torch.Tensor], source_optimizer: Mapping,
                      critic: nn.Module) -> tuple[dict[str, torch.Tensor], dict]:
    """The source critic's state dict and Adam state restricted to the parameters of ``critic``.

    ``source_state``: the source critic's ``state_dict``; ``source_optimizer``: its optimiser's
    ``state_dict`` (one param group, indices in the source critic's ``named_parameters`` order).
    Returns (state dict for ``critic.load_state_dict``, optimiser state for ``Adam.load_state_dict``).
    Raises :class:`ForkError` if ``critic`` has a parameter or buffer the source lacks, a shape differs,
    or the source's optimiser state does not match its parameters."""
    params = [name for name, _ in critic.named_parameters()]
    buffers = {name for name, _ in critic.named_buffers()}
    target = critic.state_dict()
    missing = [k for k in target if k not in source_state]
    if missing:
        raise ForkError(f"the new critic has {len(missing)} tensors the source lacks (e.g. {missing[0]}): "
                        "a fork can drop a head, not add one")
    for k, v in target.items():
        if tuple(source_state[k].shape) != tuple(v.shape):
            raise ForkError(f"{k}: shape {tuple(source_state[k].shape)} in the source, {tuple(v.shape)} here")
    # the source's parameters in its named_parameters order: its state-dict keys less the buffers
    # (state_dict lists each module's parameters, then its buffers, children in the same order)
    dropped_buffers = {k for k in source_state if k not in target and not _is_parameter_name(k)}
    source_params = [k for k in source_state if k not in buffers and k not in dropped_buffers]
    groups = source_optimizer["param_groups"]
    if len(groups) != 1 or len(groups[0]["params"]) != len(source_params):
        raise ForkError(f"the source optimiser has {sum(len(g['params']) for g in groups)} parameters in "
                        f"{len(groups)} group(s), its critic {len(source_params)}")
    index_of = {name: i for i, name in enumerate(source_params)}
    old_ids = groups[0]["params"]
    state = {new: source_optimizer["state"][old_ids[index_of[name]]]
             for new, name in enumerate(params) if old_ids[index_of[name]] in source_optimizer["state"]}
    group = {**groups[0], "params": list(range(len(params)))}
    return {k: source_state[k] for k in target}, {"state": state, "param_groups": [group]}


def _is_parameter_name(key: str) -> bool:
    """Whether a source tensor the new critic lacks is a parameter: the critic's heads hold only conv /
    linear ``weight`` and ``bias`` parameters and no buffers. A wrong guess cannot pass silently: the
    count of source parameters must equal the source optimiser's (``fork_critic_state``)."""
    return key.rsplit(".", 1)[-1] in {"weight", "bias"}
