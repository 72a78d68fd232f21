"""The world model's anchors as growable arrays (struct of arrays), and the box overlap the merging of duplicates uses."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["AnchorTable", "inside_share"]


class AnchorTable:
    """The anchors as growable arrays (struct of arrays), compacted when many are retired."""

    def __init__(self, k: int, measured: tuple[str, ...]) -> None:
        self.k, self.size, self.capacity = k, 0, 0
        self.names = measured
        self._fields: dict[str, tuple[tuple[int, ...], Any, Any]] = {
            "centroid": ((3,), float, 0.0), "axes": ((3, 3), float, 0.0), "extents": ((3,), float, 0.0),
            "confidence": ((k,), float, np.nan), "distribution": ((k,), float, 1.0 / k), "label": ((), np.int64, -1),
            "atypicality": ((k,), float, np.nan),
            "first_seen": ((), float, 0.0), "last_seen": ((), float, 0.0), "n_obs": ((), np.int64, 0),
            "n_conf": ((), np.int64, 0), "misses": ((), np.int64, 0), "alive": ((), bool, False),
            "serial": ((), np.int64, -1), "track": ((), object, ""),
            **{f"m:{n}": ((), float, np.nan) for n in measured}}
        for name, (shape, dtype, fill) in self._fields.items():
            setattr(self, name.replace("m:", "measured_"), np.full((0, *shape), fill, dtype=dtype))
        self.grow(64)

    def _attr(self, name: str) -> str:
        return name.replace("m:", "measured_")

    def grow(self, need: int) -> None:
        if need <= self.capacity:
            return
        cap = max(need, 2 * self.capacity, 64)
        for name, (shape, dtype, fill) in self._fields.items():
            old = getattr(self, self._attr(name))
            new = np.full((cap, *shape), fill, dtype=dtype)
            new[: self.size] = old[: self.size]
            setattr(self, self._attr(name), new)
        self.capacity = cap

    def compact(self) -> None:
        keep = np.flatnonzero(self.alive[: self.size])
        for name in self._fields:
            arr = getattr(self, self._attr(name))
            arr[: len(keep)] = arr[keep]
            arr[len(keep): self.size] = self._fields[name][2]
        self.size = len(keep)

    def measured(self, name: str) -> NDArray[np.float64]:
        return getattr(self, f"measured_{name}")


_GRID = np.stack(np.meshgrid(*(np.linspace(-0.4, 0.4, 5),) * 2, np.linspace(-0.4, 0.4, 3), indexing="ij"), -1).reshape(-1, 3)


def inside_share(a: AnchorTable, boxes: NDArray[np.intp], other: NDArray[np.intp] | int) -> NDArray[np.float64]:
    """Share of a grid of points spread through each box ``boxes[i]`` that lies inside box ``other`` (or ``other[i]``)."""
    pts = a.centroid[boxes, None, :] + np.einsum("nij,ngj->ngi", a.axes[boxes], _GRID * a.extents[boxes, None, :])
    other = np.broadcast_to(other, boxes.shape)
    local = np.einsum("nij,ngi->ngj", a.axes[other], pts - a.centroid[other, None, :])
    inside = (np.abs(local) <= 0.5 * a.extents[other, None, :] + 1e-9).all(axis=2)
    return inside.mean(axis=1)
