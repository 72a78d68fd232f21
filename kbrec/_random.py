"""The one helper that turns a ``random_state`` argument into a NumPy generator (never global RNG state)."""

from __future__ import annotations

import numpy as np

__all__ = ["RandomState", "check_random_state"]

RandomState = int | np.random.Generator | np.random.SeedSequence | None


def check_random_state(random_state: RandomState) -> np.random.Generator:
    """A ``numpy.random.Generator`` from None (fresh entropy), an int seed, a SeedSequence or a Generator (used as is)."""
    if isinstance(random_state, np.random.Generator):
        return random_state
    if random_state is None or isinstance(random_state, (int, np.integer, np.random.SeedSequence)):
        return np.random.default_rng(random_state)
    raise ValueError(f"random_state must be None, an int, a SeedSequence or a numpy Generator; got {random_state!r}")
