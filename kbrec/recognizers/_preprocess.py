"""Feature standardisation fitted on training data, with a principled treatment of missing values.

Each feature is centred and scaled by its training mean and standard deviation (NaN ignored). A missing value is
then replaced by 0, the training mean, and, for every feature that was missing somewhere in the training data, a
0/1 "missing" indicator column is appended, so that the model can learn what absence itself says (mean imputation
with missingness indicators). A feature never missing in training that is missing at prediction time is imputed
with its mean alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Standardizer"]


@dataclass(frozen=True)
class Standardizer:
    mean: NDArray[np.float64]
    scale: NDArray[np.float64]
    indicators: NDArray[np.int64]   # columns that get a missing-value indicator

    @classmethod
    def fit(cls, x: NDArray[np.float64]) -> Standardizer:
        if x.shape[1] == 0:
            return cls(np.zeros(0), np.ones(0), np.zeros(0, dtype=np.int64))
        finite = np.isfinite(x)
        count = finite.sum(axis=0)
        safe = np.where(finite, x, 0.0)
        mean = np.where(count > 0, safe.sum(axis=0) / np.maximum(count, 1), 0.0)
        var = np.where(count > 1, (np.where(finite, x - mean, 0.0) ** 2).sum(axis=0) / np.maximum(count - 1, 1), 1.0)
        scale = np.sqrt(var)
        scale = np.where((scale > 1e-12) & np.isfinite(scale), scale, 1.0)
        return cls(mean, scale, np.flatnonzero(~finite.all(axis=0)).astype(np.int64))

    @property
    def n_out(self) -> int:
        return len(self.mean) + len(self.indicators)

    def transform(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        z = (x - self.mean) / self.scale
        finite = np.isfinite(z)
        if finite.all() and not len(self.indicators):
            return z
        missing = ~finite
        z[missing] = 0.0
        if len(self.indicators):
            z = np.concatenate([z, missing[:, self.indicators].astype(float)], axis=1)
        return z

    def to_arrays(self, prefix: str) -> dict[str, NDArray]:
        return {f"{prefix}_mean": self.mean, f"{prefix}_scale": self.scale, f"{prefix}_indicators": self.indicators}

    @classmethod
    def from_arrays(cls, arrays: dict[str, NDArray], prefix: str) -> Standardizer:
        """The standardiser a model file stored; ValueError when its arrays do not fit together (a corrupt file)."""
        mean, scale = np.asarray(arrays[f"{prefix}_mean"], float), np.asarray(arrays[f"{prefix}_scale"], float)
        raw = np.asarray(arrays[f"{prefix}_indicators"])
        if mean.ndim != 1 or scale.shape != mean.shape or raw.ndim != 1 or raw.dtype.kind not in "iu":
            raise ValueError(f"{prefix} standardiser arrays of shapes {mean.shape}, {scale.shape}, {raw.shape} do not fit together")
        indicators = raw.astype(np.int64)
        if not (np.isfinite(mean).all() and np.isfinite(scale).all() and (scale > 0).all()) \
                or ((indicators < 0) | (indicators >= len(mean))).any():
            raise ValueError(f"{prefix} standardiser arrays hold impossible values (NaN, scales <= 0, indicator columns out of range)")
        return cls(mean, scale, indicators)
