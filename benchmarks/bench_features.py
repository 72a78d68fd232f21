"""Benchmark: feature extraction for one 50-object real-style scene (boxes, context edges computed) (issue 3).

Target: <= 5 ms median (the published online system spent 64 ms per frame on features).

    .venv/bin/python benchmarks/bench_features.py [--repeats 200]
"""

from __future__ import annotations

import argparse

import numpy as np
from _common import median_seconds

from kbrec import load_domain
from kbrec.features import FeatureExtractor
from kbrec.geometry import Primitives, Supports, rotation_z
from kbrec.scenes import SceneBatch


def real_style_scene(n: int, rng: np.random.Generator, domain: str) -> SceneBatch:
    """``n`` boxes of random size and yaw, as a segmenter would give them (no edges: the context range decides)."""
    if domain == "tabletop":
        centroid = np.column_stack([rng.uniform(-0.7, 0.7, n), rng.uniform(-0.45, 0.45, n), np.full(n, 0.8)])
        extents = rng.uniform(0.02, 0.25, (n, 3))
        supports = Supports(np.array([[0.0, 0.0, 0.75]]), np.array([[[0.7, 0.45], [-0.7, 0.45], [-0.7, -0.45], [0.7, -0.45]]]))
    else:
        centroid = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(0, 2, n)])
        extents = rng.uniform(0.05, 1.0, (n, 3))
        supports = Supports.none(1)
    prims = Primitives.boxes(centroid, extents, rotation_z(rng.uniform(0, 2 * np.pi, n)))
    measured = {"planarity": rng.uniform(0, 1, n), "colorHueVariation": rng.uniform(0, 1, n)}
    return SceneBatch.one_scene(scene_id="frame", primitives=prims, measured=measured, supports=supports)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print(f"one 50-object scene: context edges + all features of the default set, median of {args.repeats} (target <= 5 ms)")
    for name in ("home", "tabletop"):
        domain = load_domain(name)
        fx = FeatureExtractor(domain)
        scene = real_style_scene(50, rng, name)
        out = fx.transform(scene)
        seconds = median_seconds(lambda: fx.transform(scene), args.repeats, warmup=5)
        print(f"  {name:<9} {seconds * 1000:6.2f} ms  ({len(out.edges)} edges, {out.node_features.shape[1]} unary, "
              f"{out.edge_features.shape[1]} pairwise features)")


if __name__ == "__main__":
    main()
