"""The statistics of refinement: robust estimates from labelled data, pooled with the ontology's value as a prior.

A knowledge-elicited typical value with its deviation counts as ``weight`` samples (the prior weight plus every
sample an earlier refinement used). The data's robust location (median) and spread (1.4826 x the median absolute
deviation, a consistent estimate of a normal's standard deviation that one outlier cannot move) are pooled with it
as a normal-inverse-gamma update would pool a mean and a variance:

    location = (w m0 + n x) / (w + n)
    variance = (w s0^2 + n s^2 + w n / (w + n) (x - m0)^2) / (w + n)

so 4 samples move a value a little and 300 move it nearly all the way, and pooling the same data twice equals pooling
it once with twice its count. Probabilities pool as a beta-binomial: ``(w p0 + hits) / (w + n)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["robust_location_spread", "pool_normal", "pool_probability"]

_MAD_TO_STD = 1.4826          # median absolute deviation of a normal, in standard deviations
_MEAN_ABS_TO_STD = 1.2533     # mean absolute deviation of a normal, in standard deviations


def robust_location_spread(values: NDArray[np.float64]) -> tuple[float, float]:
    """Median and a robust standard deviation of finite ``values`` (at least one). Where more than half the values
    are equal (MAD = 0) the mean absolute deviation stands in, so that a spread is 0 only when all values are."""
    x = np.asarray(values, dtype=float)
    centre = float(np.median(x))
    deviation = np.abs(x - centre)
    mad = float(np.median(deviation))
    spread = _MAD_TO_STD * mad if mad > 0 else _MEAN_ABS_TO_STD * float(np.mean(deviation))
    return centre, spread


def pool_normal(prior_mean: float, prior_std: float, weight: float, mean: float, std: float, n: int) -> tuple[float, float]:
    """Pool a prior (``prior_mean``, ``prior_std`` worth ``weight`` samples) with data (``mean``, ``std`` of ``n``
    samples): the pooled location and standard deviation (see the module docstring)."""
    if n <= 0:
        return prior_mean, prior_std
    total = weight + n
    location = (weight * prior_mean + n * mean) / total
    variance = (weight * prior_std**2 + n * std**2 + weight * n / total * (mean - prior_mean) ** 2) / total
    return float(location), float(np.sqrt(max(variance, 0.0)))


def pool_probability(prior: float, weight: float, hits: int, n: int) -> float:
    """Beta-binomial pooling of a prior probability worth ``weight`` trials with ``hits`` of ``n``."""
    if n <= 0:
        return prior
    return float((weight * prior + hits) / (weight + n))
