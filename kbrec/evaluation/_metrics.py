"""Recognition metrics as the published method defines them (Ruiz-Sarmiento et al. 2015, Eqs. 8-14).

precision(c) = |recognised(c) ∩ gt(c)| / |recognised(c)|;  recall(c) = |recognised(c) ∩ gt(c)| / |gt(c)|;
macro precision and recall average them over the classes; micro precision and recall pool all objects (they are
equal when every object has one class); the F-measure is the harmonic mean of macro precision and macro recall.

Conventions for empty cases: a class that occurs in the ground truth but is never predicted has precision 0; a class
predicted but absent from the ground truth has recall undefined; a class absent from both is left out. Macro
averages run over the classes whose value is defined, and the report lists which classes those are.

An object the recogniser rejects as ``unknown`` (predicted -1) is counted apart: it is recognised as no class, so it
lowers recall and leaves precision alone (micro precision then exceeds micro recall). Probabilities, when given,
are scored by the expected calibration error: over 15 equal-width bins of the top probability, the mean gap between
it and the accuracy of the objects in the bin, weighted by the bin's share of objects.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["EvaluationReport", "evaluate_labels", "confusion_matrix", "expected_calibration_error"]


def confusion_matrix(truth: NDArray[np.int64], predicted: NDArray[np.int64], n_classes: int) -> NDArray[np.int64]:
    """Counts ``[true class, predicted class]``, shape (n_classes, n_classes)."""
    return np.bincount(truth * n_classes + predicted, minlength=n_classes * n_classes).reshape(n_classes, n_classes)


def expected_calibration_error(probabilities: NDArray[np.float64], truth: NDArray[np.int64], bins: int = 15) -> float:
    """The expected calibration error of ``probabilities`` (n, n_classes) against ``truth`` (n,), in [0, 1]."""
    if len(truth) == 0:
        return float("nan")
    top = probabilities.max(axis=1)
    hit = probabilities.argmax(axis=1) == truth
    which = np.minimum((top * bins).astype(np.int64), bins - 1)
    count = np.bincount(which, minlength=bins)
    gap = np.abs(np.bincount(which, weights=hit, minlength=bins) - np.bincount(which, weights=top, minlength=bins))
    return float(gap.sum() / len(truth)) if count.sum() else float("nan")


@dataclass(frozen=True)
class EvaluationReport:
    """Metrics of one evaluation, with what was evaluated (model, ontology, feature set, data)."""

    classes: tuple[str, ...]
    confusion: NDArray[np.int64]
    precision: NDArray[np.float64]      # per class; NaN where undefined
    recall: NDArray[np.float64]         # per class; NaN where undefined
    support: NDArray[np.int64]          # ground-truth objects per class
    predicted: NDArray[np.int64]        # objects predicted per class
    context: dict[str, Any] = field(default_factory=dict)
    unknown: NDArray[np.int64] | None = None   # per true class, objects rejected as unknown
    calibration_error: float | None = None     # expected calibration error of the probabilities, when given

    @property
    def n_unknown(self) -> int:
        return 0 if self.unknown is None else int(self.unknown.sum())

    @property
    def n_objects(self) -> int:
        return int(self.confusion.sum()) + self.n_unknown

    @property
    def correct(self) -> int:
        return int(np.trace(self.confusion))

    @property
    def micro_precision(self) -> float:
        return self.correct / max(int(self.predicted.sum()), 1)

    @property
    def micro_recall(self) -> float:
        return self.correct / max(int(self.support.sum()), 1)

    @property
    def macro_precision(self) -> float:
        defined = ~np.isnan(self.precision)
        return float(np.mean(self.precision[defined])) if defined.any() else float("nan")

    @property
    def macro_recall(self) -> float:
        defined = ~np.isnan(self.recall)
        return float(np.mean(self.recall[defined])) if defined.any() else float("nan")

    @property
    def f_measure(self) -> float:
        """Harmonic mean of macro precision and macro recall (the published Eq. 14)."""
        p, r = self.macro_precision, self.macro_recall
        return 2 * p * r / (p + r) if p + r > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The JSON report (see README 'Evaluation' for its fields)."""
        def num(x: float) -> float | None:
            return None if np.isnan(x) else round(float(x), 6)

        return {
            "format": "kbrec-evaluation", "version": 1, **self.context,
            "n_objects": self.n_objects, "correct": self.correct,
            "micro_precision": num(self.micro_precision), "micro_recall": num(self.micro_recall),
            "macro_precision": num(self.macro_precision), "macro_recall": num(self.macro_recall),
            "f_measure": num(self.f_measure), "unknown": self.n_unknown,
            "calibration_error": None if self.calibration_error is None else num(self.calibration_error),
            "per_class": {c: {"precision": num(self.precision[k]), "recall": num(self.recall[k]),
                              "support": int(self.support[k]), "predicted": int(self.predicted[k]),
                              "unknown": 0 if self.unknown is None else int(self.unknown[k])}
                          for k, c in enumerate(self.classes)},
            "classes": list(self.classes), "confusion": self.confusion.tolist(),
        }

    def format(self) -> str:
        """A readable table: per-class precision, recall and counts, then the averages."""
        width = max(12, *(len(c) for c in self.classes))
        lines = [f"{'class':<{width}} {'precision':>9} {'recall':>7} {'support':>8} {'predicted':>9}"]
        for k, c in enumerate(self.classes):
            if self.support[k] == 0 and self.predicted[k] == 0:
                continue
            p = "-" if np.isnan(self.precision[k]) else f"{100 * self.precision[k]:.1f}"
            r = "-" if np.isnan(self.recall[k]) else f"{100 * self.recall[k]:.1f}"
            lines.append(f"{c:<{width}} {p:>9} {r:>7} {self.support[k]:>8} {self.predicted[k]:>9}")
        unknown = f", unknown {self.n_unknown} (recognised as no class)" if self.n_unknown else ""
        micro = (f"micro precision/recall {100 * self.micro_precision:.2f} %" if not self.n_unknown else
                 f"micro precision {100 * self.micro_precision:.2f} %, micro recall {100 * self.micro_recall:.2f} %")
        lines += ["", f"objects {self.n_objects}, correct {self.correct}{unknown}", micro,
                  f"macro precision {100 * self.macro_precision:.2f} %, macro recall {100 * self.macro_recall:.2f} %, "
                  f"F-measure {100 * self.f_measure:.2f} %"]
        if self.calibration_error is not None:
            lines.append(f"expected calibration error {100 * self.calibration_error:.2f} % (15 bins)")
        return "\n".join(lines)


def evaluate_labels(truth: NDArray[np.int64], predicted: NDArray[np.int64], classes: tuple[str, ...], *,
                    probabilities: NDArray[np.float64] | None = None, **context: Any) -> EvaluationReport:
    """Metrics for predicted against true class indices (objects with truth -1, unlabelled, are skipped; a
    prediction of -1 is the recogniser's ``unknown``). ``probabilities`` (n, n_classes) add the calibration error."""
    truth, predicted = np.asarray(truth, dtype=np.int64), np.asarray(predicted, dtype=np.int64)
    if truth.shape != predicted.shape:
        raise ValueError(f"truth has {truth.shape[0]} objects but the predictions {predicted.shape[0]}")
    keep = truth >= 0
    k = len(classes)
    known = keep & (predicted >= 0)
    confusion = confusion_matrix(truth[known], predicted[known], k)
    unknown = np.bincount(truth[keep & (predicted < 0)], minlength=k)
    tp = np.diag(confusion).astype(float)
    support = confusion.sum(axis=1) + unknown
    predicted_counts = confusion.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(predicted_counts > 0, tp / np.maximum(predicted_counts, 1), np.where(support > 0, 0.0, np.nan))
        recall = np.where(support > 0, tp / np.maximum(support, 1), np.nan)
    ece = None
    if probabilities is not None:
        ece = expected_calibration_error(np.asarray(probabilities)[keep], truth[keep])
    return EvaluationReport(tuple(classes), confusion, precision, recall, support, predicted_counts, dict(context),
                            unknown, ece)
