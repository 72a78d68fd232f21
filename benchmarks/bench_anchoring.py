"""Benchmark: the world model's per-frame cost (issue 7) against the number of anchors it holds.

A frame of 15 detections (boxes with local confidences) on a table is anchored (SVM similarity + Hungarian),
related (context expansion through a KD-tree), recognised jointly with the CRF (features + BP marginals, labels
their argmax) and written back into the anchors. The world is first filled with N anchors spread over a restaurant of tables, so
that the frame's neighbourhood holds a table's worth of them and the rest are far away, as in a real world model.

Targets: <= 10 ms median with 100 anchors (the published system: 64 ms features + 5 ms MAP), <= 50 ms with 10,000.

    .venv/bin/python benchmarks/bench_anchoring.py [--frames 40]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from kbrec import load_domain
from kbrec.anchoring import Detections, World, train_crf, train_matcher
from kbrec.geometry import Camera
from kbrec.synth import SceneGenerator


def frame_detections(batch, s: int, rng: np.random.Generator, offset: np.ndarray, k: int) -> Detections:
    det = Detections.from_scene(batch, s)
    conf = rng.dirichlet(np.ones(k) * 0.3, size=len(det))
    noise = rng.normal(0, 0.004, det.centroid.shape)
    return Detections(det.centroid + offset + noise, det.axes, det.extents, conf, None, det.measured,
                      det.support_centre + offset, det.support_polygon + offset[:2])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=40)
    args = parser.parse_args()
    domain = load_domain("tabletop")
    k = len(domain.class_names)
    matcher = train_matcher(domain, random_state=0)
    crf = train_crf(domain, n_scenes=1500, random_state=0)
    rng = np.random.default_rng(0)
    tables = SceneGenerator(domain, random_state=1).sample(800)
    print(f"per-frame world update (match + scene graph + features + CRF marginals, labels their argmax + update), median of {args.frames} frames")
    print(f"   {'anchors':>8} {'median':>9} {'p90':>9} {'graph nodes':>12}")
    for n_anchors in (100, 1000, 10_000):
        world = World(domain, crf, matcher=matcher)
        side = int(np.ceil(np.sqrt(n_anchors / 15)))  # tables on a grid, 6 m apart
        placed, t, s = 0, 0.0, 0
        while placed < n_anchors:
            offset = np.array([6.0 * (s % side), 6.0 * (s // side), 0.0])
            det = frame_detections(tables, s % tables.n_scenes, rng, offset, k)
            det = det.take(np.arange(min(len(det), n_anchors - placed)))
            world.observe(det, Camera(tuple(offset + [1.2, 0, 1.3]), tuple(offset + [0, 0, 0.75])), timestamp=t)
            placed, t, s = placed + len(det), t + 0.05, s + 1  # quick enough that none ages past max_unseen
        times, nodes = [], []
        for f in range(args.frames):  # revisit the first table from varying stops
            az = 2 * np.pi * f / args.frames
            cam = Camera((1.1 * np.cos(az), 1.1 * np.sin(az), 1.3), (0.0, 0.0, 0.75), max_range=2.5)
            det = frame_detections(tables, 0, rng, np.zeros(3), k)
            start = time.perf_counter()
            r = world.observe(det, cam, timestamp=t)
            times.append(time.perf_counter() - start)
            nodes.append(len(r.objects) + len(r.context))
            t += 1.0
        print(f"   {len(world):>8} {1000 * statistics.median(times):>7.2f}ms {1000 * np.percentile(times, 90):>7.2f}ms "
              f"{statistics.median(nodes):>12.0f}")


if __name__ == "__main__":
    main()
