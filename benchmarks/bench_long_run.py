"""Benchmark: a long run of the world model (issue 9): 10,000 frames of a waiter robot at a table that is cleared
and laid anew every 40 frames, with a StoreMirror writing the world into an on-disk store every 10 frames.

Detections are the synthetic table's objects in the camera's view, with 1 cm of centroid noise and 5 % of extent
noise (no rendering: 10,000 rendered frames would take an hour). Every 500 frames the script records the median
time per frame, the process's resident memory, the anchors alive and the store's statements; it prints the curve
and draws it (experiments/results/long_run.png). Memory must level off (retired anchors are released, the change
log is bounded) and the time per frame must not grow with the elapsed time.

    .venv/bin/python benchmarks/bench_long_run.py [--frames 10000]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from kbrec import load_domain
from kbrec.anchoring import Detections, World, train_crf, train_matcher
from kbrec.simulation import waiter_cameras
from kbrec.synth import SceneGenerator
from kbrec.writeback import StoreMirror, WorldStore, WriteContext

RESULTS = Path(__file__).resolve().parents[1] / "experiments" / "results"


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def visible(det: Detections, mask: np.ndarray, rng: np.random.Generator) -> Detections:
    """The detections in view, with sensor noise on their boxes."""
    n = int(mask.sum())
    return dataclasses.replace(det, centroid=det.centroid[mask] + rng.normal(0.0, 0.01, (n, 3)),
                               axes=det.axes[mask], extents=det.extents[mask] * rng.normal(1.0, 0.05, (n, 3)).clip(0.8),
                               track_ids=None if det.track_ids is None else det.track_ids[mask],
                               measured={k: v[mask] for k, v in det.measured.items()})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--window", type=int, default=500)
    args = parser.parse_args()
    domain = load_domain("tabletop")
    world = World(domain, train_crf(domain, n_scenes=300, random_state=0), matcher=train_matcher(domain, n_scenes=40))
    per_table = 40
    tables = SceneGenerator(domain, random_state=3).sample(args.frames // per_table + 1)
    rng = np.random.default_rng(0)
    rows, times, walls = [], [], []
    with tempfile.TemporaryDirectory() as folder:
        store = WorldStore(folder)
        mirror = StoreMirror(world, store, WriteContext(robot="waiter"), interval=20.0)  # every 10 frames of 2 s
        start_all = time.perf_counter()
        for f in range(args.frames):
            k = f // per_table
            if f % per_table == 0:
                det = Detections.from_scene(tables, k)
                cameras = waiter_cameras(tables, k, 8, rng)
            camera = cameras[f % 8]
            frame = visible(det, camera.in_view(det.centroid, margin=25.0), rng)
            start = time.perf_counter()
            result = world.observe(frame, camera, timestamp=2.0 * f)
            walls.append(time.perf_counter() - start)  # with the mirror's write (SHACL-checked) every 10th frame
            times.append(result.seconds)  # the world model's own work
            if (f + 1) % args.window == 0:
                rows.append({"frame": f + 1, "ms_per_frame": 1000 * statistics.median(times[-args.window:]),
                             "p95_ms": 1000 * sorted(times[-args.window:])[int(0.95 * (args.window - 1))],
                             "with_store_ms": 1000 * statistics.mean(walls[-args.window:]),
                             "rss_mb": rss_mb(), "anchors": len(world), "store_statements": len(store),
                             "elapsed_s": time.perf_counter() - start_all})
                r = rows[-1]
                print(f"frame {r['frame']:>6}: {r['ms_per_frame']:5.2f} ms/frame (p95 {r['p95_ms']:5.2f}; with the store "
                      f"writes {r['with_store_ms']:5.2f} on average), "
                      f"{r['rss_mb']:6.0f} MB, {r['anchors']:>3} anchors, {r['store_statements']:>5} statements "
                      f"in the store, {r['elapsed_s']:5.0f} s", flush=True)
        mirror.close()
        store.close()
    first, last = rows[0], rows[-1]
    later = [r["rss_mb"] for r in rows[len(rows) // 2:]]
    print(f"time per frame, first vs last {args.window} frames: {first['ms_per_frame']:.2f} vs "
          f"{last['ms_per_frame']:.2f} ms; resident memory over the second half: {min(later):.0f}-{max(later):.0f} MB")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "long_run.json").write_text(json.dumps(rows, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    x = [r["frame"] for r in rows]
    a.plot(x, [r["ms_per_frame"] for r in rows], marker="o", label="median")
    a.plot(x, [r["p95_ms"] for r in rows], marker=".", ls="--", label="95th percentile")
    a.set_ylabel("ms per frame")
    a.set_ylim(bottom=0)
    a.legend()
    b.plot(x, [r["rss_mb"] for r in rows], marker="o", color="C2")
    b.set_ylabel("resident memory (MB)")
    b.set_xlabel("frame")
    b.set_ylim(bottom=0)
    fig.suptitle(f"{args.frames} frames of the world model (a table laid anew every {per_table} frames)")
    fig.tight_layout()
    fig.savefig(RESULTS / "long_run.png", dpi=100)
    print(f"curve: {RESULTS / 'long_run.png'}, {RESULTS / 'long_run.json'}")


if __name__ == "__main__":
    main()
