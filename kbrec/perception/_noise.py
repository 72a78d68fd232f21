"""The depth sensor's noise model, shared by the renderer (which adds it) and the segmentation (which allows for it).

A structured-light camera (Kinect, PrimeSense, RealSense D4xx) measures depth by disparity, so its depth noise
grows with the square of the distance: Nguyen, Izadi and Lovell (2012) measured sigma(d) = 1.2 mm + 1.9 mm (d - 0.4 m)²
for the Kinect, about 4 cm at 5 m. A plane five metres away is therefore a slab of several centimetres, and a
fragment a few millimetres across at that range is noise, not an object.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["DEPTH_NOISE", "depth_sigma"]

DEPTH_NOISE: tuple[float, float] = (0.0012, 0.0019)
"""(base in m, quadratic term in 1/m) of sigma(d) = base + quadratic (d - 0.4 m)²: the Kinect's (Nguyen et al. 2012)."""

_NEAREST = 0.4  # metres: the distance of least noise in the model above


def depth_sigma(distance: ArrayLike, noise: tuple[float, float] = DEPTH_NOISE) -> NDArray[np.float64]:
    """Standard deviation of a depth measurement at ``distance`` metres from the sensor."""
    base, quadratic = noise
    return base + quadratic * (np.asarray(distance, dtype=np.float64) - _NEAREST) ** 2
