"""What perception makes of objects of each class: a bank of real observations of rendered objects (the local
recogniser's confidence vector, how much of the object's extents a partial view showed, how far its box centre
moved). Sampling it gives synthetic training scenes (for the CRF and the anchoring matcher) realistic
observations, so that models trained from the ontology alone meet perceived data as it is."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kbrec._random import RandomState, check_random_state
from kbrec.geometry import Primitives
from kbrec.recognizers.model_file import float_array, load_model_file, malformed_file, names, save_model_file

__all__ = ["ObservationBank"]

_KIND = "observation-bank"


@dataclass(frozen=True)
class ObservationBank:
    """Observations of held-out rendered objects, grouped by their true class.

    Attributes
    ----------
    class_names : tuple of str
    vectors : ndarray of shape (m, k)
        The local recogniser's confidence vector for each observed object.
    labels : ndarray of int, shape (m,)
        True class of each observation.
    extent_ratio : ndarray of shape (m, 3) or None
        Perceived / true (length, width, height).
    offset : ndarray of shape (m, 3) or None
        Perceived minus true box centre in the object's (length, width, up) frame, metres.
    """

    class_names: tuple[str, ...]
    vectors: NDArray[np.float64]
    labels: NDArray[np.int64]
    extent_ratio: NDArray[np.float64] | None = None
    offset: NDArray[np.float64] | None = None

    @classmethod
    def from_rendered(cls, class_names: tuple[str, ...], proba: NDArray[np.float64], rendered: Any) -> ObservationBank:
        """From a :class:`kbrec.perception.RenderedObjects` set and the recogniser's probabilities on it."""
        labels = np.asarray(rendered.graphs.labels, np.int64)
        keep = labels >= 0
        ratio = None if rendered.extent_ratio is None else np.asarray(rendered.extent_ratio, float)[keep]
        offset = None if rendered.offset is None else np.asarray(rendered.offset, float)[keep]
        return cls(tuple(class_names), np.asarray(proba, float)[keep], labels[keep], ratio, offset)

    def _rows(self, labels: NDArray[np.int64], rng: np.random.Generator) -> NDArray[np.intp]:
        """A random bank row of each object's class (-1 where the class has none)."""
        k = len(self.class_names)
        order = np.argsort(self.labels, kind="stable")
        counts = np.bincount(self.labels, minlength=k)
        starts = np.concatenate([[0], np.cumsum(counts)])
        out = np.full(len(labels), -1, dtype=np.intp)
        for c in np.unique(labels[labels >= 0]):
            rows = np.flatnonzero(labels == c)
            if counts[c]:
                out[rows] = order[starts[c] + rng.integers(0, counts[c], len(rows))]
        return out

    def sample(self, labels: NDArray[np.int64], random_state: RandomState = None) -> NDArray[np.float64]:
        """One confidence vector per object of true class ``labels[i]``, from that class's observations (a smoothed
        one-hot vector for a class the bank has none of; uniform for unlabelled objects)."""
        rng = check_random_state(random_state)
        labels = np.asarray(labels, np.int64)
        k = len(self.class_names)
        rows = self._rows(labels, rng)
        out = np.full((len(labels), k), 1.0 / k)
        out[rows >= 0] = self.vectors[rows[rows >= 0]]
        unseen = (rows < 0) & (labels >= 0)
        out[unseen] = 0.5 / k
        out[unseen, labels[unseen]] += 0.5
        return out

    def perceive(self, batch: Any, random_state: RandomState = None, *, geometry: bool = True, confidence: bool = True) -> Any:
        """The batch as perception would deliver it: each object gets the confidence vector and (with ``geometry``)
        the partial-view extents and centre shift of one real observation of its class."""
        from kbrec.perception import upright_frame

        rng = check_random_state(random_state)
        out = replace(batch, confidence=self.sample(batch.labels, rng)) if confidence else batch
        if not geometry or self.extent_ratio is None or self.offset is None:
            return out
        p = batch.primitives
        rows = self._rows(np.asarray(batch.labels, np.int64), rng)
        has = rows >= 0
        ext, frame = upright_frame(p)
        ratio = np.ones((len(p), 3))
        shift = np.zeros((len(p), 3))
        ratio[has], shift[has] = self.extent_ratio[rows[has]], self.offset[rows[has]]
        new_ext = ext * ratio
        centroid = p.centroid + np.einsum("nij,nj->ni", frame, shift)
        # Boxes become upright (length, width, height) boxes in their own frame, as segmentation gives them.
        prims = Primitives(centroid, frame, new_ext, p.is_patch, p.area)
        return replace(out, primitives=prims)

    def save(self, path: str | Path) -> Path:
        """Write the bank as a kbrec model file (``.npz`` arrays + JSON metadata, no pickle)."""
        meta = {"recognizer": _KIND, "classes": list(self.class_names)}
        arrays = {"vectors": self.vectors, "labels": self.labels}
        if self.extent_ratio is not None and self.offset is not None:
            arrays.update(extent_ratio=self.extent_ratio, offset=self.offset)
        return save_model_file(path, meta, arrays)

    @classmethod
    def load(cls, path: str | Path) -> ObservationBank:
        """Read a bank written by ``save``; a ModelFileError naming the file for a missing, foreign or corrupt one."""
        meta, arrays = load_model_file(path, kind=_KIND, what="an observation bank")
        with malformed_file(path, _KIND, remedy="collect it again"):
            classes = names(meta["classes"], "classes")
            vectors, labels = float_array(arrays, "vectors", 2), np.asarray(arrays["labels"], np.int64)
            m, geometry = len(labels), "extent_ratio" in arrays and "offset" in arrays
            ratio, offset = (float_array(arrays, "extent_ratio", 2), float_array(arrays, "offset", 2)) if geometry else (None, None)
            if labels.ndim != 1 or vectors.shape != (m, len(classes)) or (geometry and not ratio.shape == offset.shape == (m, 3)):
                raise ValueError("the observation bank's arrays have inconsistent shapes")
            if ((labels < 0) | (labels >= len(classes))).any():
                raise ValueError("the observation bank holds labels outside its classes")
            bank = cls(classes, vectors, labels, ratio, offset)
        return bank
