"""Replaying bags through the world model: a detector's boxes and rendered point-cloud frames in, anchors out as
Detection3DArray and MarkerArray, in both storage formats; and the bad input that must leave everything as it was."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from kbrec.perception import scene_camera
from kbrec.ros import (
    DETECTIONS_TOPIC,
    LEVEL_FRAME,
    MARKERS_TOPIC,
    POINTCLOUD2,
    BagError,
    cloud_to_msg,
    replay_bag,
)
from tests.ros.bags import (
    DETECTION3D_ARRAY,
    STEP,
    T0,
    TF_MESSAGE,
    camera_pose,
    cloud_message,
    detection_array,
    read_bag,
    robot_bag,
    robot_tf,
    static_tf,
    tf_message,
    tree_digest,
    write_bag,
)
from tests.ros.conftest import truth_boxes


def apart(batch) -> list[int]:
    """The objects of scene 0 more than 6 cm from every other: synthetic tables have knives lying through mugs, which
    the world model rightly folds into one object."""
    centroid, _ = truth_boxes(batch)
    gap = np.linalg.norm(centroid[:, None, :2] - centroid[None, :, :2], axis=2) + np.eye(len(centroid))
    return [int(i) for i in np.flatnonzero(gap.min(axis=1) > 0.06)]


def detector_bag(path: Path, batch, storage: str = "sqlite3", *, frame_id: str = "map", to_frame=None) -> Path:
    """Four frames of a detector that sees every object of scene 0 (set apart), then all again, then each half."""
    objects = apart(batch)
    views = [objects, objects, objects[::2], objects[1::2]]
    messages = []
    for f, objects in enumerate(views):
        if to_frame is not None:  # the detector's frame in the map: the inverse of map-to-frame
            edge = ("map", frame_id, np.linalg.inv(to_frame))
            messages.append(("/tf", TF_MESSAGE, tf_message([edge], T0 + f * STEP), T0 + f * STEP))
        msg = detection_array(batch, objects, T0 + f * STEP, frame_id=frame_id, to_frame=to_frame)
        messages.append(("/detections", DETECTION3D_ARRAY, msg, T0 + f * STEP + 1))
    return write_bag(path, messages, storage=storage)


def check_final_detections(out: dict, batch, frame: str) -> None:
    """The last Detection3DArray holds one detection per object the detector saw, at its box, with its class as the
    top hypothesis."""
    centroid, names = truth_boxes(batch)
    _, last = out[DETECTIONS_TOPIC][-1]
    assert last.header.frame_id == frame and len(last.detections) == len(apart(batch)) >= 8
    for d in last.detections:
        p = d.bbox.center.position
        j = int(np.argmin(np.linalg.norm(centroid - [p.x, p.y, p.z], axis=1)))
        assert np.linalg.norm(centroid[j] - [p.x, p.y, p.z]) < 1e-6
        assert d.results[0].hypothesis.class_id == names[j] and d.id.startswith("anchor-")


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_detectors_bag_round_trip(tmp_path, tabletop, table_scenes, matcher, storage) -> None:
    bag = detector_bag(tmp_path / "in", table_scenes, storage)
    before = tree_digest(bag)
    report = replay_bag(bag, tabletop, output=tmp_path / "out", storage=storage, matcher=matcher)
    assert (report.kind, report.topic, report.frames, report.skipped) == ("detections", "/detections", 4, 0)
    assert len(report.anchors) == len(apart(table_scenes)) and report.world_frame == "map"
    assert report.written == {DETECTIONS_TOPIC: 4, MARKERS_TOPIC: 4}
    assert tree_digest(bag) == before  # the input is only read
    out = read_bag(tmp_path / "out")
    assert [t for t, _ in out[DETECTIONS_TOPIC]] == [T0 + f * STEP + 1 for f in range(4)]  # at the frames' bag times
    check_final_detections(out, table_scenes, "map")
    ids = [[d.id for d in msg.detections] for _, msg in out[DETECTIONS_TOPIC]]
    assert ids[0] == ids[-1]  # anchors keep their ids from frame to frame
    markers = out[MARKERS_TOPIC][-1][1].markers
    assert len(markers) == 2 * len(report.anchors)
    assert "anchors in frame map" in report.format() and "frames/s" in report.format()


def test_detections_in_a_camera_frame_are_placed_with_tf(tmp_path, tabletop, table_scenes, matcher) -> None:
    to_camera = np.linalg.inv(camera_pose(scene_camera(table_scenes, 0)))
    bag = detector_bag(tmp_path / "in", table_scenes, frame_id="camera", to_frame=to_camera)
    report = replay_bag(bag, tabletop, output=tmp_path / "out", tf=True, matcher=matcher)
    assert report.world_frame == "map" and report.frames == 4
    check_final_detections(read_bag(tmp_path / "out"), table_scenes, "map")


# ---------------------------------------------------------------- bad input
def no_output(tmp_path: Path) -> None:
    """Nothing was written beside the input: no output bag, no temporary folder."""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]


def test_garbage_is_not_a_bag(tmp_path, tabletop, matcher) -> None:
    (tmp_path / "in").write_bytes(b"\x00" * 64)
    with pytest.raises(BagError, match="in: not a readable rosbag2 bag"):
        replay_bag(tmp_path / "in", tabletop, output=tmp_path / "out", matcher=matcher)
    no_output(tmp_path)
    assert (tmp_path / "in").read_bytes() == b"\x00" * 64


def test_a_missing_topic_or_one_of_another_type(tmp_path, tabletop, table_scenes, matcher) -> None:
    bag = detector_bag(tmp_path / "in", table_scenes)
    before = tree_digest(bag)
    with pytest.raises(BagError, match=r"in: no topic /camera/points; its topics: /detections "
                                       r"\(vision_msgs/msg/Detection3DArray\)\. Give --cloud-topic"):
        replay_bag(bag, tabletop, output=tmp_path / "out", cloud_topic="/camera/points", matcher=matcher)
    with pytest.raises(BagError, match="topic /detections holds vision_msgs/msg/Detection3DArray, not "
                                       "sensor_msgs/msg/PointCloud2; give --cloud-topic"):
        replay_bag(bag, tabletop, output=tmp_path / "out", cloud_topic="/detections", matcher=matcher)
    with pytest.raises(BagError, match="tf was asked for \\(--tf\\), but the bag has no /tf or /tf_static topic"):
        replay_bag(bag, tabletop, output=tmp_path / "out", tf=True, matcher=matcher)
    no_output(tmp_path)
    assert tree_digest(bag) == before


def test_a_malformed_cloud_stops_the_replay_and_writes_nothing(tmp_path, tabletop, matcher) -> None:
    good = cloud_to_msg(np.random.default_rng(0).uniform(0, 1, (40, 3)), stamp=T0, frame_id="map")
    bad = cloud_to_msg(np.zeros((40, 3)), stamp=T0 + STEP, frame_id="map")
    bad.data = bad.data[:100]
    bag = write_bag(tmp_path / "in", [("/points", POINTCLOUD2, good, T0), ("/points", POINTCLOUD2, bad, T0 + STEP)])
    before = tree_digest(bag)
    with pytest.raises(BagError, match=r"in: topic /points, message 1: PointCloud2 data holds 100 bytes, but height x "
                                       r"row_step = 1 x 480 = 480; the message is malformed"):
        replay_bag(bag, tabletop, output=tmp_path / "out", matcher=matcher)
    no_output(tmp_path)
    assert tree_digest(bag) == before


def test_a_detector_of_an_older_vision_msgs_is_read_with_its_own_types_and_refused(tmp_path, tabletop,
                                                                                    matcher) -> None:
    """A Foxy-era vision_msgs 2.x bag: its definitions are used to decode it, and its layout is then named."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    foxy = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in {
        "vision_msgs/msg/ObjectHypothesisWithPose": "string id\nfloat64 score\ngeometry_msgs/PoseWithCovariance pose\n",
        "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size\n",
        "vision_msgs/msg/Detection3D": "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
                                       "vision_msgs/BoundingBox3D bbox\nsensor_msgs/PointCloud2 source_cloud\n",
        "vision_msgs/msg/Detection3DArray": "std_msgs/Header header\nvision_msgs/Detection3D[] detections\n",
    }.items():
        types.update(get_types_from_msg(text, name))
    foxy.register(types)
    t = foxy.types
    pose = t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.8),
                                       orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="map")
    hyp = t["vision_msgs/msg/ObjectHypothesisWithPose"](
        id="Mug", score=0.9, pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)))
    det = t["vision_msgs/msg/Detection3D"](
        header=header, results=[hyp], source_cloud=cloud_to_msg(np.zeros((0, 3))),
        bbox=t["vision_msgs/msg/BoundingBox3D"](center=pose, size=t["geometry_msgs/msg/Vector3"](x=0.1, y=0.1, z=0.1)))
    with Writer(tmp_path / "in", version=8) as w:
        conn = w.add_connection("/detections", DETECTION3D_ARRAY, typestore=foxy)
        msg = t["vision_msgs/msg/Detection3DArray"](header=header, detections=[det])
        w.write(conn, T0, foxy.serialize_cdr(msg, DETECTION3D_ARRAY))
    with pytest.raises(BagError, match="in: topic /detections, message 0: Detection3DArray is not in the layout of "
                                       "vision_msgs 4.x"):
        replay_bag(tmp_path / "in", tabletop, output=tmp_path / "out", matcher=matcher)
    no_output(tmp_path)


def test_frames_never_connected_to_the_world_are_an_error(tmp_path, tabletop, matcher) -> None:
    cloud = cloud_to_msg(np.ones((10, 3)), stamp=T0, frame_id="lidar")
    bag = write_bag(tmp_path / "in", [("/tf", TF_MESSAGE, tf_message([("map", "odom", np.eye(4))], T0), T0),
                                      ("/points", POINTCLOUD2, cloud, T0 + 1)])
    with pytest.raises(BagError, match="none of the 1 frames on /points could be placed in the world: passed over: no "
                                       "transform yet from lidar to map"):
        replay_bag(bag, tabletop, output=tmp_path / "out", tf=True, matcher=matcher)
    no_output(tmp_path)


def test_replay_help_has_examples(capsys) -> None:
    from kbrec.cli import main

    with pytest.raises(SystemExit):
        main(["replay", "--help"])
    out = capsys.readouterr().out
    assert "examples:" in out and "--tf" in out and "ros2 bag play" in out and "/kbrec/markers" in out


def test_conflicting_options_are_refused_first(tmp_path, tabletop) -> None:
    with pytest.raises(ValueError, match="storage not supported: 'bag'"):
        replay_bag(tmp_path / "in", tabletop, storage="bag")
    with pytest.raises(ValueError, match="not both"):
        replay_bag(tmp_path / "in", tabletop, cloud_topic="/a", detections_topic="/b")
    with pytest.raises(ValueError, match="with tf the transforms say where up is"):
        replay_bag(tmp_path / "in", tabletop, tf=True, up=(0, -1, 0))


# ---------------------------------------------------------------- rendered point clouds
def centres(msg) -> np.ndarray:
    return np.array([[d.bbox.center.position.x, d.bbox.center.position.y, d.bbox.center.position.z]
                     for d in msg.detections])


def check_boxes_near_truth(anchors_xyz: np.ndarray, batch, views) -> None:
    """Every object that showed >= 300 points in some view has an anchor within 10 cm of its centre (a partial view
    shifts a box), and most anchors lie within 5 cm of an object (the rest are fragments)."""
    centroid, _ = truth_boxes(batch)
    seen = np.max([v.visible_points for v in views], axis=0) >= 300
    gaps = np.linalg.norm(centroid[:, None, :] - anchors_xyz[None, :, :], axis=2)
    assert (gaps[seen].min(axis=1) < 0.10).all()
    assert (gaps.min(axis=0) < 0.05).mean() >= 0.7


def check_first_frame_as_segmented_directly(first, tabletop, view) -> None:
    """After the first frame the anchors are the segments of that frame as kbrec segments the same organised
    cloud in the world frame without any bag: the camera frame, float32 and the tf chain lose nothing that matters."""
    from kbrec.perception import default_params, segment

    seg = segment(view.organised(), default_params(tabletop), transform=np.eye(4))
    direct = seg.scene.primitives.centroid
    got = centres(first)
    assert abs(len(got) - len(direct)) <= 1
    gaps = np.linalg.norm(got[:, None, :] - direct[None, :, :], axis=2).min(axis=1)
    assert np.mean(gaps < 0.01) >= 0.9


@pytest.mark.slow
@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_robots_point_cloud_bag_round_trip(tmp_path, tabletop, table_scenes, table_views, crf, matcher,
                                             storage) -> None:
    bag = robot_bag(tmp_path / "in", table_views, storage)
    before = tree_digest(bag)
    report = replay_bag(bag, tabletop, crf, output=tmp_path / "out", storage=storage, tf=True, matcher=matcher)
    assert (report.kind, report.frames, report.skipped, report.world_frame) == ("cloud", 3, 0, "map")
    assert report.stages["segmentation"] > 0 and report.stages["world model"] > 0
    assert tree_digest(bag) == before
    out = read_bag(tmp_path / "out")
    assert [t for t, _ in out[DETECTIONS_TOPIC]] == [T0 + f * STEP + 5_000_000 for f in range(3)]
    _, last = out[DETECTIONS_TOPIC][-1]
    assert last.header.frame_id == "map" and len(last.detections) == len(report.anchors)
    assert {d.results[0].hypothesis.class_id for d in last.detections} <= set(tabletop.class_names)
    check_first_frame_as_segmented_directly(out[DETECTIONS_TOPIC][0][1], tabletop, table_views[0])
    check_boxes_near_truth(centres(last), table_scenes, table_views)
    # seen from three stops, the objects are anchored once each: most anchors were observed more than once
    assert np.mean([a.observations > 1 for a in report.anchors]) >= 0.6
    assert len(out[MARKERS_TOPIC]) == 3


@pytest.mark.slow
def test_a_static_camera_without_tf_is_levelled_with_up(tmp_path, tabletop, table_scenes, table_views, crf,
                                                        matcher) -> None:
    from kbrec.perception import render_scene

    same = [render_scene(table_scenes, tabletop, table_views[0].camera, scene=0, random_state=s) for s in range(2)]
    messages = [("/points", POINTCLOUD2, cloud_message(f, T0 + i * STEP), T0 + i * STEP) for i, f in enumerate(same)]
    bag = write_bag(tmp_path / "in", messages)
    report = replay_bag(bag, tabletop, crf, output=tmp_path / "out", up=(0.0, -1.0, 0.0), matcher=matcher)
    assert report.world_frame == LEVEL_FRAME and report.frames == 2
    assert any("levelled on the floor" in n for n in report.notes)
    assert np.mean([a.observations == 2 for a in report.anchors]) >= 0.7  # the same levelled frame twice
    _, last = read_bag(tmp_path / "out")[DETECTIONS_TOPIC][-1]
    z = [d.bbox.center.position.z for d in last.detections]
    assert 0.7 < np.median(z) < 0.95  # on the table top, above the floor at z = 0


@pytest.mark.slow
def test_kbrec_replay_on_the_command_line(tmp_path, tabletop, table_views, crf, capsys) -> None:
    from kbrec.cli import main
    from kbrec.writeback import WorldStore

    from kbrec.perception import train_point_recognizer

    bag = robot_bag(tmp_path / "in.bag", table_views[:2], "mcap")
    model = crf.save(tmp_path / "crf.npz", domain=tabletop)
    points, _ = train_point_recognizer(tabletop, n_scenes=3, views=1, random_state=0)  # a token one: only its use counts
    local = points.save(tmp_path / "points.npz", domain=tabletop)
    code = main(["replay", str(bag), str(model), "--local", str(local), "--tf", "-o", str(tmp_path / "out.bag"),
                 "--storage", "mcap", "--store", str(tmp_path / "kb"), "--robot", "waiter", "-q"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "replayed 2 frames of /camera/depth/points (sensor_msgs/msg/PointCloud2)" in captured.out
    assert "frames/s" in captured.out and "anchors in frame map" in captured.out and "local recognition" in captured.out
    assert "wrote" in captured.err and "anchors into" in captured.err
    out = read_bag(tmp_path / "out.bag")
    n = len(out[DETECTIONS_TOPIC][-1][1].detections)
    stored = WorldStore(tmp_path / "kb").query(
        "SELECT (COUNT(?a) AS ?n) WHERE { ?a a <https://w3id.org/kbrec/ontologies/core#Anchor> }")
    assert n > 5 and stored[0]["n"] == n
    # bad input on the command line: exit 2, the message on stderr, nothing written
    assert main(["replay", str(bag), str(model), "--cloud-topic", "/nope", "-o", str(tmp_path / "x.bag"), "-q"]) == 2
    assert "kbrec replay: " in capsys.readouterr().err and not (tmp_path / "x.bag").exists()


# ---------------------------------------------------------------- perception processes
def test_shares_of_the_frames_together_are_the_frames_of_one(tmp_path, tabletop, table_views) -> None:
    """Perceived in two shares (every other frame each), the frames are those of one share, frame for frame: the
    same frames passed over before tf begins, the world frame chosen at the same frame, the same detections
    (the table tracked from two frames back instead of one moves a box by a millimetre at most)."""
    from kbrec.perception import default_params
    from kbrec.ros import PerceptionJob, perceive_frames

    bag = robot_bag(tmp_path / "in", [*table_views, table_views[0]], tf_from=1)
    job = PerceptionJob(bag=bag, topic="/camera/depth/points", kind="cloud", tf_topics=("/tf", "/tf_static"),
                        domain=tabletop, params=default_params(tabletop), tf=True)
    alone = list(perceive_frames(job))
    shared = sorted([*perceive_frames(job, 0, 2), *perceive_frames(job, 1, 2)], key=lambda s: s.index)
    assert [s.index for s in alone] == [s.index for s in shared] == [0, 1, 2, 3]
    assert alone[0].perceived is None and shared[0].perceived is None and "no transform yet" in alone[0].note
    for a, b in zip(alone[1:], shared[1:]):
        assert (a.frame, b.frame) == ("map", "map") and (a.bag_time, a.stamp) == (b.bag_time, b.stamp)
        da, db = a.perceived.detections, b.perceived.detections
        assert len(da) == len(db) > 5
        assert np.abs(da.centroid - db.centroid).max() < 1e-3


@pytest.mark.slow
def test_perception_processes_give_the_anchors_one_process_gives(tmp_path, tabletop, table_views, crf,
                                                                   matcher) -> None:
    bag = robot_bag(tmp_path / "in", [*table_views, *table_views[::-1]])
    one = replay_bag(bag, tabletop, crf, output=tmp_path / "one", tf=True, matcher=matcher, workers=0)
    two = replay_bag(bag, tabletop, crf, output=tmp_path / "two", tf=True, matcher=matcher, workers=2)
    assert (one.workers, two.workers, one.frames, two.frames) == (0, 2, 6, 6)
    assert one.waiting == 0 and two.waiting > 0 and two.stages["segmentation"] > 0
    assert "side by side" in two.format() and "side by side" not in one.format()
    assert [a.class_name for a in one.anchors] == [a.class_name for a in two.anchors]
    assert np.abs(np.array([a.centroid for a in one.anchors]) - [a.centroid for a in two.anchors]).max() < 2e-3
    a, b = read_bag(tmp_path / "one"), read_bag(tmp_path / "two")
    assert [t for t, _ in a[DETECTIONS_TOPIC]] == [t for t, _ in b[DETECTIONS_TOPIC]]
    assert [len(m.detections) for _, m in a[DETECTIONS_TOPIC]] == [len(m.detections) for _, m in b[DETECTIONS_TOPIC]]


def test_workers_must_not_be_negative(tmp_path, tabletop, table_views, capsys) -> None:
    from kbrec.cli import main

    bag = robot_bag(tmp_path / "in", table_views[:1])
    with pytest.raises(ValueError, match="workers must be 0 .* or -1"):
        replay_bag(bag, tabletop, workers=-2)
    with pytest.raises(SystemExit):
        main(["replay", str(bag), "m.npz", "--workers", "-1"])
    assert "not a number of processes" in capsys.readouterr().err


def test_notes_that_differ_in_their_numbers_are_printed_as_one() -> None:
    from kbrec._cli_replay import grouped_notes

    notes = {"dropped 124621 of 307200 points": 1, "dropped 123086 of 307200 points": 2,
             "dropped 2 parts smaller than 6.5 cm": 3, "levelled on the floor": 1,
             "in.bag:/points#3: thinned to 300000": 1, "in.bag:/points#12: thinned to 300000": 1,
             "tilt -1.5 deg": 1, "tilt -0.5 deg": 1, "seg-2 cut": 1}
    assert grouped_notes(notes) == [("dropped 123086 to 124621 of 307200 points", 3),
                                    ("dropped 2 parts smaller than 6.5 cm", 3),
                                    ("in.bag:/points#3 to 12: thinned to 300000", 2), ("tilt -1.5 to -0.5 deg", 2),
                                    ("levelled on the floor", 1), ("seg-2 cut", 1)]


def test_the_world_frame_is_chosen_at_the_same_frame_in_every_share(tmp_path, tabletop, table_views) -> None:
    """odom is connected from the first frame, map only from the second: one process places every frame in odom
    (the world frame is kept from the first frame that has one), and so does every share, although the second
    share's first frame is one that map already reaches."""
    from kbrec.perception import default_params
    from kbrec.ros import PerceptionJob, perceive_frames
    from tests.ros.bags import BASE_TO_CAMERA

    messages = []
    for f, view in enumerate(table_views):
        t = T0 + f * STEP
        if f == 0:
            base = camera_pose(view.camera) @ np.linalg.inv(BASE_TO_CAMERA)
            messages += [("/tf_static", TF_MESSAGE, static_tf(t), t), ("/tf", TF_MESSAGE, tf_message([("odom", "base_link", base)], t), t)]
        else:
            messages.append(("/tf", TF_MESSAGE, robot_tf(view.camera, t), t))
        messages.append(("/camera/depth/points", POINTCLOUD2, cloud_message(view, t), t + 5_000_000))
    bag = write_bag(tmp_path / "in", messages)
    job = PerceptionJob(bag=bag, topic="/camera/depth/points", kind="cloud", tf_topics=("/tf", "/tf_static"),
                        domain=tabletop, params=default_params(tabletop), tf=True)
    assert [s.frame for s in perceive_frames(job)] == ["odom"] * 3
    assert [s.frame for s in perceive_frames(job, 1, 2)] == ["odom"]


def test_a_malformed_cloud_in_a_perception_process_stops_the_replay_at_its_frame(tmp_path, tabletop, table_views,
                                                                                   matcher) -> None:
    views = [*table_views, table_views[0]]
    bag = robot_bag(tmp_path / "in", views)
    messages = read_bag(bag)
    clouds = messages["/camera/depth/points"]
    bad = clouds[3][1]
    bad.data = bad.data[:1000]  # frame 3: the second process's second frame
    out = [("/tf_static", TF_MESSAGE, m, t) for t, m in messages["/tf_static"]]
    out += [("/tf", TF_MESSAGE, m, t) for t, m in messages["/tf"]]
    out += [("/camera/depth/points", POINTCLOUD2, m, t) for t, m in clouds]
    damaged = write_bag(tmp_path / "damaged", sorted(out, key=lambda m: m[3]))
    with pytest.raises(BagError, match=r"damaged: topic /camera/depth/points, message 3: PointCloud2 data holds 1000 "
                                       r"bytes"):
        replay_bag(damaged, tabletop, output=tmp_path / "out", tf=True, matcher=matcher, workers=2)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_with_perception_processes_the_replay_loops_time_adds_up(tmp_path, tabletop, table_views, crf,
                                                                 matcher) -> None:
    bag = robot_bag(tmp_path / "in", table_views)
    report = replay_bag(bag, tabletop, crf, output=tmp_path / "out", tf=True, matcher=matcher, workers=2)
    here = report.waiting + sum(report.stages[s] for s in ("world model", "writing", "other"))
    assert report.stages["other"] >= 0 and here == pytest.approx(report.seconds, rel=1e-6)
    perceiving = sum(report.stages[s] for s in ("decoding", "segmentation", "local recognition"))
    assert 0 < perceiving and report.stages["segmentation"] > 0 and report.stages["decoding"] > 0


def test_a_frame_between_two_transforms_is_placed_between_them(tmp_path, tabletop, table_views) -> None:
    """tf at 2.5 frames/s, the cloud stamped half-way between two of its transforms and recorded before the
    second: the frame waits for it and the camera is placed half-way, as tf2 would place it (with the latest
    transform before it, it would be 10 cm off)."""
    from kbrec.geometry import Camera
    from kbrec.perception import default_params
    from kbrec.ros import PerceptionJob, perceive_frames

    cam = table_views[0].camera
    shift = np.array([0.2, 0.0, 0.0])
    moved = Camera(tuple(np.add(cam.position, shift)), tuple(np.add(cam.target, shift)), fov_deg=cam.fov_deg,
                   width=cam.width, height=cam.height, max_range=cam.max_range)
    messages = [("/tf_static", TF_MESSAGE, static_tf(T0), T0), ("/tf", TF_MESSAGE, robot_tf(cam, T0), T0),
                ("/camera/depth/points", POINTCLOUD2, cloud_message(table_views[0], T0 + STEP), T0 + STEP),
                ("/tf", TF_MESSAGE, robot_tf(moved, T0 + 2 * STEP), T0 + 2 * STEP + 1)]
    bag = write_bag(tmp_path / "in", messages)
    job = PerceptionJob(bag=bag, topic="/camera/depth/points", kind="cloud", tf_topics=("/tf", "/tf_static"),
                        domain=tabletop, params=default_params(tabletop), tf=True)
    (seen,) = perceive_frames(job)
    np.testing.assert_allclose(seen.perceived.camera.position, np.add(cam.position, shift / 2), atol=1e-6)
    # cut before the second transform, the bag places the frame with the one it has
    (seen,) = perceive_frames(replace(job, bag=write_bag(tmp_path / "cut", messages[:3])))
    np.testing.assert_allclose(seen.perceived.camera.position, cam.position, atol=1e-6)
