"""Benchmark: ``kbrec replay`` on a generated ROS 2 bag (issue 18, item 5): can it keep up with 15 frames/s of
640x480 clouds?

The bag is the waiter robot going round a synthetic restaurant table: --frames organised 640x480 colour clouds in
the camera's optical frame (NaN where a ray hit nothing, 4.9 MB each), the robot's pose on /tf and the camera mount
on /tf_static, 15 frames/s of bag time. It is replayed through the online world model (the chain from the camera to
map from tf, segmentation, optionally the local point recogniser, anchoring and the CRF) into an output bag of
Detection3DArray and MarkerArray, median of --repeats runs per configuration:

1. clouds, CRF only, sqlite3 in and out (perception processes as ``kbrec replay`` starts them: one per core);
2. the same in one process (``--workers 0``: reading, segmentation and the world model take turns);
3. the peer, in the same run: the same clouds without their pixel grid (height 1, the holes left out, as some
   drivers send them), so segmentation clusters with a k-d tree instead of along the image;
4. clouds, CRF + point recogniser confidences (the full system), sqlite3;
5. the same in MCAP;
6. a detector's Detection3DArray of the same table instead of clouds (the world model and the bag I/O alone).

The runs go round by round (each configuration once per round), so that the machine's changing speed (it is
shared) affects every line alike, and the ratio to the peer holds within one benchmark run.

Each line gives frames/s and where the time goes per frame: decoding (reading the bag, CDR, PointCloud2 to
arrays), segmentation, local recognition (these three in the perception processes, side by side, where there are
any), world model (anchoring + CRF), writing (the output messages), other, and the replay loop's waiting for the
perception processes. The first replay starts the server the perception processes are forked from: its imports
(about 3 s) come before that replay's clock starts (``kbrec replay`` starts it first thing, so that they overlap
the loading of its models).

    .venv/bin/python benchmarks/bench_replay.py [--frames 30] [--repeats 3] [--point-scenes 12]
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Writer
from scipy.spatial.transform import Rotation

from kbrec import load_domain
from kbrec.anchoring import train_crf, train_matcher
from kbrec.perception import render_scene, retain_freed_memory, train_point_recognizer
from kbrec.ros import (
    DETECTION3D_ARRAY,
    POINTCLOUD2,
    STAGES,
    STORAGES,
    TF_MESSAGE,
    box_pose,
    cloud_to_msg,
    make_header,
    replay_bag,
    typestore,
)
from kbrec.simulation import waiter_cameras
from kbrec.synth import SceneGenerator

CAMERA = "camera_color_optical_frame"
T0, STEP = 1_700_000_000_000_000_000, 1_000_000_000 // 15


def organised(frame) -> tuple[np.ndarray, np.ndarray]:
    """A rendered frame as the camera delivers it: a point per pixel in the optical frame, NaN where nothing was hit."""
    cloud = frame.organised()
    return frame.camera.to_camera(cloud.points), cloud.colors


def tf(parent: str, child: str, matrix: np.ndarray, stamp: int):
    t = typestore().types
    x, y, z, w = Rotation.from_matrix(matrix[:3, :3]).as_quat()
    edge = t["geometry_msgs/msg/TransformStamped"](
        header=make_header(parent, stamp), child_frame_id=child,
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=float(matrix[0, 3]), y=float(matrix[1, 3]), z=float(matrix[2, 3])),
            rotation=t["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w))))
    return t["tf2_msgs/msg/TFMessage"](transforms=[edge])


def detections(batch, stamp: int):
    t = typestore().types
    p, names = batch.primitives, batch.class_names
    out = []
    for i in range(int(batch.node_ptr[1])):
        pose = box_pose(p.centroid[i], p.axes[i])
        hyp = t["vision_msgs/msg/ObjectHypothesisWithPose"](
            hypothesis=t["vision_msgs/msg/ObjectHypothesis"](class_id=names[int(batch.labels[i])], score=0.7),
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)))
        size = t["geometry_msgs/msg/Vector3"](x=float(p.extents[i, 0]), y=float(p.extents[i, 1]), z=float(p.extents[i, 2]))
        out.append(t["vision_msgs/msg/Detection3D"](header=make_header("map", stamp), results=[hyp], id="",
                                                    bbox=t["vision_msgs/msg/BoundingBox3D"](center=pose, size=size)))
    return t["vision_msgs/msg/Detection3DArray"](header=make_header("map", stamp), detections=out)


def write_bags(folder: Path, domain, n_frames: int) -> tuple[dict[str, Path], Path, float, float]:
    """The robot's bag in both storage formats and a detector's bag; returns them, the seconds rendering took and the
    mean number of returns (non-NaN points) per frame."""
    batch = SceneGenerator(domain, random_state=21).sample(1)
    cameras = waiter_cameras(batch, 0, n_frames, np.random.default_rng(3))
    start = time.perf_counter()
    frames = [render_scene(batch, domain, cam, scene=0, random_state=i) for i, cam in enumerate(cameras)]
    render_s = time.perf_counter() - start
    store = typestore()
    bags = {}
    for storage in (*STORAGES, "unorganised"):
        path = folder / f"robot-{storage}"
        with Writer(path, version=8, storage_plugin=STORAGES.get(storage, STORAGES["sqlite3"])) as w:
            c_tf = w.add_connection("/tf", TF_MESSAGE, typestore=store)
            c_cloud = w.add_connection("/camera/depth/points", POINTCLOUD2, typestore=store)
            for i, frame in enumerate(frames):
                pose = np.eye(4)
                pose[:3, :3], pose[:3, 3] = frame.camera.rotation, frame.camera.position
                stamp = T0 + i * STEP
                w.write(c_tf, stamp, store.serialize_cdr(tf("map", CAMERA, pose, stamp), TF_MESSAGE))
                points, colors = organised(frame)
                if storage == "unorganised":  # the returns alone, as a driver without the pixel grid sends them
                    valid = np.isfinite(points[:, 0])
                    msg = cloud_to_msg(points[valid], colors[valid], frame_id=CAMERA, stamp=stamp)
                else:
                    msg = cloud_to_msg(points, colors, shape=(480, 640), frame_id=CAMERA, stamp=stamp)
                w.write(c_cloud, stamp + 1, store.serialize_cdr(msg, POINTCLOUD2))
        bags[storage] = path
    detector = folder / "detector"
    with Writer(detector, version=8) as w:
        conn = w.add_connection("/detections", DETECTION3D_ARRAY, typestore=store)
        for i in range(n_frames):
            w.write(conn, T0 + i * STEP, store.serialize_cdr(detections(batch, T0 + i * STEP), DETECTION3D_ARRAY))
    return bags, detector, render_s, float(np.mean([len(f.cloud) for f in frames]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--point-scenes", type=int, default=12, help="scenes the point recogniser is trained on")
    args = parser.parse_args()
    retained = retain_freed_memory()  # as `kbrec replay` does
    domain = load_domain("tabletop")
    folder = Path(tempfile.mkdtemp(prefix="bench-replay-"))
    try:
        bags, detector, render_s, returns = write_bags(folder, domain, args.frames)
        size = sum(f.stat().st_size for f in bags["sqlite3"].iterdir()) / 1e6
        print(f"bag: {args.frames} organised 640x480 colour clouds ({returns:,.0f} returns each on average, the rest "
              f"NaN) + /tf (rendered in {render_s:.1f} s), {size:.0f} MB in sqlite3")
        start = time.perf_counter()
        crf = train_crf(domain, n_scenes=1000, random_state=0)
        matcher = train_matcher(domain, random_state=0)
        points, _ = train_point_recognizer(domain, n_scenes=args.point_scenes, views=2, random_state=0)
        print(f"models: CRF (1000 synthetic scenes), matcher, point recogniser ({args.point_scenes} scenes x 2 views) "
              f"in {time.perf_counter() - start:.1f} s")
        print(f"replay, median of {args.repeats} runs (target: 15 frames/s; freed memory "
              f"{'retained for reuse, as kbrec replay asks' if retained else 'returned to the system (not glibc)'}); "
              "per frame in ms:")
        print(f"  {'configuration':<40} {'frames/s':>8} " + " ".join(f"{s:>12}" for s in STAGES)
              + f" {'waiting':>8} {'workers':>8} {'anchors':>8}")
        configs = [("clouds, CRF, sqlite3", bags["sqlite3"], None, "sqlite3", -1),
                   ("the same in one process (--workers 0)", bags["sqlite3"], None, "sqlite3", 0),
                   ("the same clouds unorganised (peer)", bags["unorganised"], None, "sqlite3", -1),
                   ("clouds, CRF + point recogniser, sqlite3", bags["sqlite3"], points, "sqlite3", -1),
                   ("clouds, CRF + point recogniser, MCAP", bags["mcap"], points, "mcap", -1),
                   ("detections (Detection3DArray), CRF", detector, None, "sqlite3", -1)]
        runs: dict[str, list] = {name: [] for name, *_ in configs}
        for r in range(args.repeats):  # round by round, so that the machine's changing speed hits every line alike
            for name, bag, local, storage, workers in configs:
                out = folder / f"out-{r}"
                runs[name].append(replay_bag(bag, domain, crf, local=local, output=out, storage=storage,
                                             tf=bag != detector, matcher=matcher, workers=workers))
                shutil.rmtree(out)
        for name, *_ in configs:
            reports = runs[name]
            report = sorted(reports, key=lambda x: x.seconds)[len(reports) // 2]
            fps = statistics.median(x.frames_per_second for x in reports)
            stages = " ".join(f"{1000 * report.stages[s] / report.frames:>12.1f}" for s in STAGES)
            print(f"  {name:<40} {fps:>8.2f} {stages} {1000 * report.waiting / report.frames:>8.1f} "
                  f"{report.workers:>8} {len(report.anchors):>8}")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
