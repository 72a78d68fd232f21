"""Benchmark: one dense scene of 1,000 to 10,000 boxes on one 1.4 x 0.9 m table, recognised as `kbrec recognize
--scenes` does (read, context edges, features, BP), next to the same boxes spread over 100 x 100 m (issue 19).

Before the context edges were capped at the domain's ``contextNeighbours`` nearest (24), 1,000 dense boxes took
12.5 s and 590 MB, 4,000 more than 120 s, and 10,000 ran to 17 GB before they were killed. Each figure is the
median of 3 fresh processes (time without the imports; peak resident memory of the process).

    .venv/bin/python benchmarks/bench_dense.py [--sizes 1000 2000 4000 10000]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import warnings
from pathlib import Path

import numpy as np
from _common import run_child

from kbrec import load_domain
from kbrec.recognizers import train

warnings.simplefilter("ignore")

CHILD = """
import time, warnings
warnings.simplefilter("ignore")
from kbrec import load_domain
from kbrec._pipeline import recognize_scenes
from kbrec.recognizers import load_model
from kbrec.scenes import SceneBatch, iter_scene_batches
domain = load_domain("tabletop")
model = load_model({model!r}, domain=domain)
start = time.perf_counter()
batch = SceneBatch.concatenate(list(iter_scene_batches({scenes!r}, classes=domain.class_names)))
result = recognize_scenes(batch, domain, model)
print(time.perf_counter() - start)
"""


def scene_file(path: Path, domain, n: int, spread: float, seed: int = 0) -> None:
    """One scene of ``n`` 5 x 5 x 3 cm boxes scattered over the table (``spread`` = 1) or a ``spread`` times wider
    square of the table's proportions."""
    rng = np.random.default_rng(seed)
    half = np.array([0.7, 0.45]) * spread
    xy = rng.uniform(-half, half, size=(n, 2))
    objects = [{"id": f"o{i}", "geometry": {"type": "box", "centroid": [float(x), float(y), 0.76],
                                            "extents": [0.05, 0.05, 0.03], "yaw": float(rng.uniform(0, np.pi))}}
               for i, (x, y) in enumerate(xy)]
    header = {"format": "kbrec-scenes", "version": 1, "domain": domain.ontology_iri,
              "classes": list(domain.class_names), "source": "benchmark"}
    polygon = [[half[0], half[1]], [-half[0], half[1]], [-half[0], -half[1]], [half[0], -half[1]]]
    scene = {"id": "dense", "support": {"centroid": [0, 0, 0.75], "polygon": polygon}, "objects": objects}
    path.write_text(json.dumps(header) + "\n" + json.dumps(scene) + "\n", encoding="utf-8")


def measure(model: Path, scenes: Path, repeats: int = 3) -> tuple[float, float]:
    runs = [run_child(CHILD.format(model=str(model), scenes=str(scenes))) for _ in range(repeats)]
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 4000, 10000])
    args = parser.parse_args()
    domain = load_domain("tabletop")
    print(f"tabletop: context range {domain.context_range} m, at most {domain.context_neighbours} neighbours per object")
    with tempfile.TemporaryDirectory() as tmp:
        model_path = Path(tmp) / "tabletop.npz"
        model, _, _ = train(domain, n_scenes=300, random_state=0)
        model.save(model_path, domain=domain, feature_set=domain.default_feature_set)
        print(f"{'boxes':>7} {'dense s':>8} {'dense MB':>9} {'spread s':>9} {'spread MB':>10} {'dense/spread':>13}")
        for n in args.sizes:
            dense, spread = Path(tmp) / f"dense-{n}.jsonl", Path(tmp) / f"spread-{n}.jsonl"
            scene_file(dense, domain, n, 1.0)
            scene_file(spread, domain, n, 100.0 / 1.4)
            (ds, dm), (ss, sm) = measure(model_path, dense), measure(model_path, spread)
            print(f"{n:>7,} {ds:>8.2f} {dm:>9.0f} {ss:>9.2f} {sm:>10.0f} {ds / ss:>12.1f}x")


if __name__ == "__main__":
    main()
