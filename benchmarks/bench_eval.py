"""Benchmark: evaluate a 10,000-object labelled scene file (read + features + inference + metrics) (issue 5).

Target: <= 5 s.

    .venv/bin/python benchmarks/bench_eval.py
"""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

from _common import median_seconds

from kbrec import load_domain
from kbrec.evaluation import evaluate_model
from kbrec.recognizers import train
from kbrec.scenes import read_scenes
from kbrec.synth import write_synthetic

warnings.simplefilter("ignore")


def main() -> None:
    office = load_domain("office")
    model, _, _ = train(office, n_scenes=1500, random_state=0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "test.jsonl"
        write_synthetic(office, 1600, path, random_state=1, progress=False)
        n_objects = read_scenes(path).n_nodes
        seconds = median_seconds(lambda: evaluate_model(model, office, path), 3)
    print(f"evaluating {n_objects:,} labelled objects (1600 office scenes; read, features, BP, metrics): "
          f"{seconds:.2f} s median of 3 (target <= 5 s)")


if __name__ == "__main__":
    main()
