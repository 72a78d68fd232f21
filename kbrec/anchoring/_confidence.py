"""What a local recogniser says about objects of each class: a bank of its real confidence vectors, sampled to give
synthetic training scenes (for the CRF with local confidences, and for the anchoring matcher) realistic ones."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from kbrec._errors import ModelFileError
from kbrec._random import RandomState, check_random_state
from kbrec.recognizers._model_io import load_model_file, save_model_file

__all__ = ["ConfidenceBank"]


@dataclass(frozen=True)
class ConfidenceBank:
    """Confidence vectors a recogniser gave to held-out objects, grouped by their true class.

    Attributes
    ----------
    class_names : tuple of str
    vectors : ndarray of shape (m, k)
    labels : ndarray of int, shape (m,)
        True class of each vector's object.
    """

    class_names: tuple[str, ...]
    vectors: NDArray[np.float64]
    labels: NDArray[np.int64]

    @classmethod
    def from_predictions(cls, class_names: tuple[str, ...], proba: NDArray[np.float64], labels: NDArray[np.int64]) -> ConfidenceBank:
        keep = np.asarray(labels) >= 0
        return cls(tuple(class_names), np.asarray(proba, float)[keep], np.asarray(labels, np.int64)[keep])

    def sample(self, labels: NDArray[np.int64], random_state: RandomState = None) -> NDArray[np.float64]:
        """One confidence vector per object of true class ``labels[i]``, drawn from that class's bank (a smoothed
        one-hot vector for classes the bank has not seen; uniform for unlabelled objects)."""
        rng = check_random_state(random_state)
        labels = np.asarray(labels, np.int64)
        k = len(self.class_names)
        out = np.full((len(labels), k), 1.0 / k)
        order = np.argsort(self.labels, kind="stable")
        counts = np.bincount(self.labels, minlength=k)
        starts = np.concatenate([[0], np.cumsum(counts)])
        for c in range(k):
            rows = np.flatnonzero(labels == c)
            if not len(rows):
                continue
            if counts[c] == 0:
                out[rows] = 0.5 / k
                out[rows, c] += 0.5
                continue
            pick = order[starts[c] + rng.integers(0, counts[c], len(rows))]
            out[rows] = self.vectors[pick]
        return out

    def save(self, path: str | Path) -> Path:
        meta = {"recognizer": "confidence-bank", "classes": list(self.class_names)}
        return save_model_file(path, meta, {"vectors": self.vectors, "labels": self.labels})

    @classmethod
    def load(cls, path: str | Path) -> ConfidenceBank:
        meta, arrays = load_model_file(path)
        if meta.get("recognizer") != "confidence-bank":
            raise ModelFileError(f"{path}: holds a {meta.get('recognizer')!r} model, not a confidence bank")
        try:
            bank = cls(tuple(meta["classes"]), np.asarray(arrays["vectors"], float), np.asarray(arrays["labels"], np.int64))
        except KeyError as exc:
            raise ModelFileError(f"{path}: incomplete confidence bank ({exc})") from None
        if bank.vectors.ndim != 2 or bank.vectors.shape[1] != len(bank.class_names) or len(bank.labels) != len(bank.vectors):
            raise ModelFileError(f"{path}: confidence bank arrays have inconsistent shapes; the file is corrupt")
        return bank
