"""Benchmark: ``kbrec refine home`` on 1,000 labelled objects (read the file, measure, estimate, write the refined
ontology with its catalog) (issue 17).

Target: <= 5 s. The peer in the same run is the floor every refinement pays: loading the home ontology and reading
the labelled file.

    .venv/bin/python benchmarks/bench_refine.py
"""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

from _common import median_seconds

from kbrec.cli import main as kbrec
from kbrec import load_domain
from kbrec.scenes import read_scenes
from kbrec.synth import write_synthetic

warnings.simplefilter("ignore")


def main() -> None:
    home = load_domain("home")
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "labelled.jsonl"
        write_synthetic(home, 85, data, random_state=1, progress=False)
        n_objects = read_scenes(data).n_nodes
        out = Path(tmp) / "home-refined.owl"

        def refine() -> None:
            assert kbrec(["refine", "home", "--scenes", str(data), "-o", str(out)]) == 0

        def floor() -> None:
            load_domain("home")
            read_scenes(data, classes=home.class_names, domain=home)

        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            seconds = median_seconds(refine, 5)
        base = median_seconds(floor, 5)
    print(f"kbrec refine home on {n_objects:,} labelled objects (85 scenes): {seconds:.2f} s median of 5 "
          f"(target <= 5 s); loading the ontology and reading the file alone: {base:.2f} s ({seconds / base:.1f}x)")


if __name__ == "__main__":
    main()
