"""Benchmark: real Kinect frames (issue 18), from ../shared/data/pcl-frames (skipped where absent).

For each of the three organised 640x480 frames (307,200 points, NaN holes) and each shipped domain's segmentation
(levelled with the camera frame's rough up, ``--up 0 -1 0``): the reference plane found and its tilt from the given
up, the segments (how many are cut by the image border, how many are smaller than the domain's smallest object:
kept, as ``kbrec segment`` and ``recognize`` keep them, to be reported unknown), the time to segment (median of ``--repeats``), and the
peer in the same run: open3d's own pipeline on the same frame (voxel grid, RANSAC ``segment_plane`` for the
dominant plane, ``cluster_dbscan`` for the rest, with kbrec's voxel size, plane band and cluster distance). With
``--models``, what every shipped domain's CRF (trained here on its ontology's synthetic scenes) says about the
segments: how many are ``unknown``. ``--plots DIR`` writes a PNG of each frame's segmentation.

    .venv/bin/python benchmarks/bench_frames.py [--repeats 5] [--models] [--plots DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _common import median_seconds

from kbrec import load_domain
from kbrec.perception import Cloud, default_params, plot_segmentation, read_cloud, segment

FRAMES = Path(__file__).resolve().parents[2] / "shared" / "data" / "pcl-frames"
NAMES = ("office1", "milk_cartoon_all_small_clorox", "laptop_box_floor")
DOMAINS = ("office", "home", "tabletop")


def open3d_pipeline(cloud: Cloud, voxel: float, band: float, eps: float, min_points: int) -> int:
    """The usual open3d recipe: down-sample, take the dominant plane out, cluster the rest. Returns the clusters."""
    pc = cloud.to_open3d().remove_non_finite_points()
    down = pc.voxel_down_sample(voxel)
    _, inliers = down.segment_plane(band, 3, 300)
    rest = down.select_by_index(inliers, invert=True)
    labels = np.asarray(rest.cluster_dbscan(eps, min_points))
    return int(labels.max(initial=-1)) + 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--models", action="store_true", help="also recognise with each domain's CRF (trains them)")
    ap.add_argument("--plots", type=Path, help="write a PNG of each frame's segmentation here")
    args = ap.parse_args()
    if not FRAMES.is_dir():
        print(f"skipped: the real frames are not here ({FRAMES})")
        return
    models = {}
    if args.models:
        from kbrec.anchoring import train_crf

        models = {d: train_crf(load_domain(d), n_scenes=800, confidences=False, random_state=0) for d in DOMAINS}
    print(f"real Kinect frames, segmented with --up 0 -1 0; median of {args.repeats}")
    print(f"  {'frame':<31} {'domain':<9} {'reference':<22} {'segments':>8} {'cut':>4} {'small':>5} {'unknown':>8} {'kbrec':>8} "
          f"{'open3d':>8} {'ratio':>6}")
    for name in NAMES:
        cloud = read_cloud(FRAMES / f"{name}.pcd")
        for dom in DOMAINS:
            domain = load_domain(dom)
            params = default_params(domain, up=(0.0, -1.0, 0.0))
            try:
                seg = segment(cloud, params, keep_small=True)  # what kbrec segment and recognize do
            except ValueError as exc:
                print(f"  {name:<31} {dom:<9} {str(exc).split(': ', 1)[1][:60]}")
                continue
            ref = seg.reference
            kind, tilt = (ref.kind, f"{ref.tilt:.0f}") if ref is not None else ("?", "?")
            seconds = median_seconds(lambda: segment(cloud, params, keep_small=True), args.repeats)
            peer = median_seconds(lambda: open3d_pipeline(cloud, params.voxel_size, params.ransac_distance,
                                                          params.cluster_eps, params.min_points), args.repeats)
            unknown = "-"
            if dom in models:
                from kbrec._pipeline import recognize_cloud

                result = recognize_cloud(cloud, domain, models[dom], params=params)
                unknown = f"{int(result.unknown.sum())}/{len(result.unknown)}"
            print(f"  {name:<31} {dom:<9} {kind + ', ' + tilt + ' deg':<22} {seg.n_segments:>8} "
                  f"{int(seg.truncated.sum()):>4} {int(seg.undersized.sum()):>5} {unknown:>8} {seconds:>7.3f}s {peer:>7.3f}s {seconds / peer:>6.2f}")
            if args.plots is not None:
                args.plots.mkdir(parents=True, exist_ok=True)
                plot_segmentation(args.plots / f"{name}-{dom}.png", cloud, seg, title=f"{name}.pcd, {dom} ({params.mode})")


if __name__ == "__main__":
    main()
