"""PNG figures of an evaluation: the row-normalised confusion matrix and per-class precision/recall bars."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg", force=False)  # noqa: E402 - files only, no screen
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from kbrec._errors import KbrecError  # noqa: E402
from kbrec.evaluation._metrics import EvaluationReport  # noqa: E402

__all__ = ["write_plots"]


def write_plots(report: EvaluationReport, folder: str | Path, *, title: str = "") -> list[Path]:
    """Write ``confusion.png`` and ``per_class.png`` into ``folder``; returns their paths."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise KbrecError(f"{folder}: exists and is not a folder; give --plots a folder to write the PNG files into")
    folder.mkdir(parents=True, exist_ok=True)
    shown = [k for k in range(len(report.classes)) if report.support[k] or report.predicted[k]]
    names = [report.classes[k] for k in shown]
    matrix = report.confusion[np.ix_(shown, shown)].astype(float)
    rows = matrix.sum(axis=1, keepdims=True)
    normalised = np.divide(matrix, rows, out=np.zeros_like(matrix), where=rows > 0)
    size = max(4.0, 0.55 * len(names) + 2.0)

    fig, ax = plt.subplots(figsize=(size + 1, size))
    image = ax.imshow(normalised, cmap="Blues", vmin=0.0, vmax=1.0)
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right")
    ax.set_yticks(range(len(names)), names)
    ax.set_xlabel("recognised as")
    ax.set_ylabel("ground truth")
    for i in range(len(names)):
        for j in range(len(names)):
            if matrix[i, j]:
                ax.text(j, i, f"{100 * normalised[i, j]:.0f}", ha="center", va="center",
                        color="white" if normalised[i, j] > 0.5 else "black", fontsize=8)
    fig.colorbar(image, ax=ax, fraction=0.046, label="fraction of the true class")
    ax.set_title(title or f"confusion matrix, micro P/R {100 * report.micro_precision:.1f} %")
    fig.tight_layout()
    confusion_path = folder / "confusion.png"
    fig.savefig(confusion_path, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(max(5.0, 0.6 * len(names) + 2.0), 4.0))
    x = np.arange(len(names))
    ax.bar(x - 0.2, np.nan_to_num(100 * report.precision[shown]), width=0.4, label="precision")
    ax.bar(x + 0.2, np.nan_to_num(100 * report.recall[shown]), width=0.4, label="recall")
    ax.set_xticks(x, names, rotation=45, ha="right")
    ax.set_ylim(0, 100)
    ax.set_ylabel("%")
    ax.legend(loc="lower right")
    ax.set_title(title or f"per class; macro P {100 * report.macro_precision:.1f} %, macro R {100 * report.macro_recall:.1f} %")
    fig.tight_layout()
    bars_path = folder / "per_class.png"
    fig.savefig(bars_path, dpi=110)
    plt.close(fig)
    return [confusion_path, bars_path]
