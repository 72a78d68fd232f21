"""Features shaped by the ontology's own model of each class, for recognisers that learn from them.

A class's typical value with its deviation is a distribution, and a log-linear model on raw values cannot say
"close to 0.74 m": it extrapolates, so the class with the largest mean area wins for anything larger than every
mean (a 44 m2 floor called Wall). The "ontology" representation therefore gives a recogniser

- the unary features themselves, with positive scale-free ones (``kbrec:logScale``: areas, volumes, elongations,
  ratios) as logarithms, and the pairwise ratios likewise;
- per class, for each unary feature that measures a typical-value property (``kbrec:correspondsToProperty``) or a
  product of them (``kbrec:multiplies``: a horizontal area from a length and a width), how far the object is from
  that class's typical value in the class's own deviations, ``z``: as ``log(1 + z^2)``, a
  robust distance (it grows like a Gaussian's log-density near the typical value and only logarithmically far
  from it, so one value off by many deviations cannot veto a class), and as ``z / sqrt(1 + z^2)``, on which side.

The "raw" representation is the published one: the features as computed, no class distances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kbrec.domain import DomainModel, Feature

__all__ = ["REPRESENTATIONS", "ClassValueModel", "log_shaped"]

REPRESENTATIONS = ("ontology", "raw")
_FLOOR = 1e-12   # log of a value <= 0 (a degenerate box) is taken at this floor, not -inf
_MIN_STD = 1e-3  # a typical value with no variability (null) still has a width: in the feature's (log) unit


def log_shaped(values: NDArray[np.float64], log_columns: NDArray[np.bool_]) -> NDArray[np.float64]:
    """``values`` (n, f) with the ``log_columns`` replaced by their logarithms (NaN stays NaN)."""
    out = values.copy()
    if log_columns.any():
        with np.errstate(invalid="ignore"):
            out[:, log_columns] = np.log(np.maximum(values[:, log_columns], _FLOOR))
        out[:, log_columns] = np.where(np.isnan(values[:, log_columns]), np.nan, out[:, log_columns])
    return out


@dataclass(frozen=True)
class ClassValueModel:
    """Each class's typical value and deviation for the unary features that measure a typical-value property, in
    the feature's shaped scale (log for log-scale features).

    Attributes
    ----------
    columns : ndarray of int, shape (n_properties,)
        The unary feature columns (of the feature set) that have class values.
    names : tuple of str
        The class-feature names, two per column: ``<feature>:distance`` and ``<feature>:side``.
    mean, std : ndarray of shape (n_classes, n_properties)
    defined : ndarray of bool, shape (n_classes, n_properties)
        Where a class states a typical value (elsewhere its class features are 0: no information).
    log_scale : ndarray of bool, shape (n_properties,)
    """

    columns: NDArray[np.int64]
    names: tuple[str, ...]
    mean: NDArray[np.float64]
    std: NDArray[np.float64]
    defined: NDArray[np.bool_]
    log_scale: NDArray[np.bool_]

    @classmethod
    def of(cls, domain: DomainModel, unary: tuple[Feature, ...]) -> ClassValueModel:
        """The class values of ``domain``'s recognised classes for the ``unary`` features that measure a property
        (``kbrec:correspondsToProperty``) or, on a log scale, a product of properties (``kbrec:multiplies`` /
        ``kbrec:divides``: the logarithms of the typical values add, their variances add)."""
        classes = domain.recognisable_classes
        columns = [j for j, f in enumerate(unary) if f.property_iri or (f.log_scale and f.factors)]
        k, p = len(classes), len(columns)
        mean, std, defined = np.zeros((k, p)), np.ones((k, p)), np.zeros((k, p), bool)
        logs = np.array([unary[j].log_scale for j in columns], bool)
        for a, c in enumerate(classes):
            values = domain.typical_values_of(c.iri)
            for b, j in enumerate(columns):
                f = unary[j]
                parts = [(f.property_iri, 1)] if f.property_iri else list(f.factors)
                found = [(values.get(prop), power) for prop, power in parts]
                if any(tv is None or (logs[b] and tv.mean <= 0) for tv, _ in found):
                    continue
                if logs[b]:
                    mean[a, b] = sum(power * np.log(tv.mean) for tv, power in found)
                    std[a, b] = max(float(np.sqrt(sum(np.log1p(tv.std / tv.mean) ** 2 for tv, _ in found))), _MIN_STD)
                else:
                    (tv, _), = found
                    mean[a, b], std[a, b] = tv.mean, max(tv.std, _MIN_STD)
                defined[a, b] = True
        names = tuple(f"{unary[j].name}:{what}" for j in columns for what in ("distance", "side"))
        return cls(np.array(columns, dtype=np.int64), names, mean, std, defined, logs)

    def class_features(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per node and class, the robust distance and side of each property: shape (n, n_classes, 2 n_properties).

        ``values`` are the unshaped unary features (n, n_unary); a missing value gives 0 (no information)."""
        x = log_shaped(values[:, self.columns], self.log_scale)                  # (n, p)
        z = np.clip((x[:, None, :] - self.mean[None]) / self.std[None], -1e6, 1e6)  # (n, k, p); NaN stays NaN
        with np.errstate(invalid="ignore"):
            distance = np.log1p(z * z)
            side = z / np.sqrt(1.0 + z * z)
        usable = np.isfinite(z) & self.defined[None]
        out = np.empty(z.shape[:2] + (2 * z.shape[2],))
        out[:, :, 0::2] = np.where(usable, distance, 0.0)
        out[:, :, 1::2] = np.where(usable, side, 0.0)
        return out
