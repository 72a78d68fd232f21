"""Measured features hidden at random, so that a recogniser trained on synthetic scenes learns what their absence
means: a box-only detector measures no planarity or colour, a real sensor sometimes fails, and a measured feature
whose definition does not match the ontology's may be set aside at recognition time (``kbrec.evaluation``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from kbrec._random import RandomState, check_random_state
from kbrec.scenes import SceneBatch

__all__ = ["MISSING_RATE", "hide_measured"]

MISSING_RATE = 0.25
"""The share of synthetic objects whose measured features (each on its own) are hidden for training."""


def hide_measured(batch: SceneBatch, rate: float = MISSING_RATE, *, random_state: RandomState = None) -> SceneBatch:
    """``batch`` with each measured feature value replaced by NaN (missing) with probability ``rate``.

    Parameters
    ----------
    batch : SceneBatch
    rate : float, default=0.25
        In [0, 1]; 0 returns the batch unchanged.
    random_state : int, Generator or None, default=None
    """
    if not 0.0 <= rate <= 1.0:
        raise ValueError(f"rate must be in [0, 1], got {rate!r}")
    if rate == 0.0 or not batch.measured:
        return batch
    rng = check_random_state(random_state)
    hidden = {name: np.where(rng.random(len(values)) < rate, np.nan, values) for name, values in batch.measured.items()}
    return replace(batch, measured=hidden)
