"""``save_policy`` / ``load_policy``: the ``policy.npz`` format as two functions."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lqrl._validation import fail
from lqrl.policies.base import Policy
from lqrl.policies.greedy import GreedyQPolicy

__all__ = ["load_policy", "save_policy"]


def save_policy(policy: Policy, path: str | os.PathLike, input_low: np.ndarray | None = None,
                input_high: np.ndarray | None = None) -> Path:
    """Write ``policy`` to ``path`` in the ``policy.npz`` format (see :meth:`Policy.save`).

    ``input_low``/``input_high`` replace a greedy policy's recorded input box.

    Parameters
    ----------
    policy : Policy
        The policy to write.
    path : path-like
        The file.
    input_low, input_high : array_like, optional
        Both or neither: a greedy policy's recorded input box.

    """
    if not isinstance(policy, Policy):
        raise fail("policy", "an lqrl Policy", type(policy).__name__)
    if isinstance(policy, GreedyQPolicy) and (input_low is not None or input_high is not None):
        if input_low is None or input_high is None:
            raise fail("input_low/input_high", "both input bounds or neither", None)
        policy = GreedyQPolicy(policy.basis, policy.theta, input_low, input_high)
    return policy.save(path)


def load_policy(path: str | os.PathLike) -> Policy:
    """Read a ``policy.npz`` written by :func:`save_policy` (or ``lqrl train``).

    Returns a callable policy: ``policy(x)`` gives the action for a state ``x``.

    Parameters
    ----------
    path : path-like
        A ``policy.npz`` file.

    """
    return Policy.load(path)
