"""Bags in and out: what a bad input bag is told, and an output bag that appears only once complete."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec.ros import DETECTION3D_ARRAY, POINTCLOUD2, BagError, InputBag, OutputBag, cloud_to_msg
from tests.ros.bags import T0, read_bag, tree_digest, write_bag


@pytest.fixture
def cloud_bag(tmp_path):
    return write_bag(tmp_path / "in", [("/points", POINTCLOUD2, cloud_to_msg(np.ones((3, 3)), stamp=T0), T0)])


@pytest.mark.parametrize("name, content, message", [
    ("junk.db3", b"\x00garbage" * 100, "junk.db3: not a readable rosbag2 bag (ReaderError: Cannot open database"),
    ("junk.mcap", b"\x00garbage" * 100, "junk.mcap: not a readable rosbag2 bag (ReaderError: File magic is invalid"),
    ("notes.txt", b"hello", "notes.txt: not a readable rosbag2 bag (ReaderError: Unrecognized storage format '.txt')"),
    ("missing.db3", None, "missing.db3: not a rosbag2 bag (no such file or folder"),
])
def test_a_file_that_is_not_a_bag_is_told_so(tmp_path, name, content, message) -> None:
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(BagError, match=message.replace("(", r"\(").replace(")", r"\)")):
        with InputBag(path):
            pass
    if content is not None:
        assert path.read_bytes() == content


def test_a_folder_without_metadata_is_not_a_bag(tmp_path) -> None:
    with pytest.raises(BagError, match="not a rosbag2 bag \\(no metadata.yaml in the folder"):
        with InputBag(tmp_path):
            pass


def test_topics_missing_or_of_another_type_name_what_the_bag_holds(cloud_bag) -> None:
    with InputBag(cloud_bag) as bag:
        assert bag.topics == {"/points": POINTCLOUD2} and bag.count("/points") == 1
        assert bag.topic(None, POINTCLOUD2, "--cloud-topic") == "/points"
        with pytest.raises(BagError, match=r"in: no topic /camera; its topics: /points \(sensor_msgs/msg/PointCloud2\)\. "
                                           r"Give --cloud-topic with one of its sensor_msgs/msg/PointCloud2 topics"):
            bag.topic("/camera", POINTCLOUD2, "--cloud-topic")
        with pytest.raises(BagError, match="topic /points holds sensor_msgs/msg/PointCloud2, not "
                                           "vision_msgs/msg/Detection3DArray; give --detections-topic"):
            bag.topic("/points", DETECTION3D_ARRAY, "--detections-topic")
        with pytest.raises(BagError, match="no vision_msgs/msg/Detection3DArray topics; give --detections-topic"):
            bag.topic(None, DETECTION3D_ARRAY, "--detections-topic")


def test_a_single_storage_file_reads_like_its_folder(cloud_bag) -> None:
    with InputBag(cloud_bag / "in.db3") as bag:
        ((topic, stamp, msg),) = list(bag.messages(["/points"]))
    assert (topic, stamp, msg.width) == ("/points", T0, 3)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_messages_not_wanted_come_undecoded_and_are_counted_per_topic(tmp_path, storage) -> None:
    """A reader that takes every other frame gets None for the rest (read, not deserialised); a damaged message it
    does not want is no error, one it wants is."""
    from kbrec.ros import TF_MESSAGE
    from tests.ros.bags import tf_message

    messages = []
    for i in range(4):
        messages.append(("/points", POINTCLOUD2, cloud_to_msg(np.full((i + 1, 3), float(i)), stamp=T0 + i), T0 + 10 * i))
        messages.append(("/tf", TF_MESSAGE, tf_message([("map", "cam", np.eye(4))], T0 + i), T0 + 10 * i + 1))
    bag = write_bag(tmp_path / "in", messages, storage=storage)
    asked = []

    def wanted(topic: str, index: int) -> bool:
        asked.append((topic, index))
        return topic == "/tf" or index % 2 == 1

    with InputBag(bag) as src:
        got = list(src.messages(["/points", "/tf"], wanted=wanted))
    assert asked == [(t, i) for i in range(4) for t in ("/points", "/tf")]
    clouds = [m for t, _, m in got if t == "/points"]
    assert clouds[0] is None and clouds[2] is None and (clouds[1].width, clouds[3].width) == (2, 4)
    assert all(m is not None for t, _, m in got if t == "/tf")
    assert [s for _, s, _ in got] == [T0 + 10 * i + k for i in range(4) for k in (0, 1)]


def test_a_damaged_message_names_its_topic_and_number(tmp_path) -> None:
    from rosbags.rosbag2 import Writer

    from kbrec.ros import typestore

    with Writer(tmp_path / "bad", version=8) as w:
        conn = w.add_connection("/points", POINTCLOUD2, typestore=typestore())
        w.write(conn, T0, typestore().serialize_cdr(cloud_to_msg(np.ones((2, 3))), POINTCLOUD2))
        w.write(conn, T0 + 1, b"\x00\x01\x00\x00\x05")  # a CDR header and then nothing
    with InputBag(tmp_path / "bad") as bag:
        stream = bag.messages(["/points"])
        next(stream)
        with pytest.raises(BagError, match="bad: topic /points, message 1: does not decode as "
                                           "sensor_msgs/msg/PointCloud2"):
            next(stream)
    with InputBag(tmp_path / "bad") as bag:  # not wanted, it is not decoded, so not an error
        assert [m is None for _, _, m in bag.messages(["/points"], wanted=lambda t, i: i == 0)] == [False, True]


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_an_output_bag_appears_complete_under_its_name(tmp_path, storage) -> None:
    msg = cloud_to_msg(np.zeros((4, 3)))
    with OutputBag(tmp_path / "out", storage=storage) as out:
        out.declare("/empty", DETECTION3D_ARRAY)
        out.write("/points", POINTCLOUD2, msg, T0)
        assert not (tmp_path / "out").exists()  # not before it is complete
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder left
    assert {f.name for f in (tmp_path / "out").iterdir()} == {"metadata.yaml", f"out.{'db3' if storage == 'sqlite3' else 'mcap'}"}
    assert out.counts == {"/empty": 0, "/points": 1}
    with InputBag(tmp_path / "out") as bag:
        assert bag.topics == {"/empty": DETECTION3D_ARRAY, "/points": POINTCLOUD2}
    assert read_bag(tmp_path / "out")["/points"][0][0] == T0


def test_a_failure_while_writing_leaves_no_bag(tmp_path) -> None:
    with pytest.raises(RuntimeError, match="crash"):
        with OutputBag(tmp_path / "out") as out:
            out.write("/points", POINTCLOUD2, cloud_to_msg(np.zeros((4, 3))), T0)
            raise RuntimeError("crash")
    assert list(tmp_path.iterdir()) == []


def test_an_existing_bag_is_never_overwritten(cloud_bag) -> None:
    before = tree_digest(cloud_bag)
    with pytest.raises(BagError, match="in: already exists; kbrec never overwrites a bag: remove it or give another "
                                       "output name"):
        OutputBag(cloud_bag)
    assert tree_digest(cloud_bag) == before
    with pytest.raises(ValueError, match="storage not supported: 'rosbag1'"):
        OutputBag(cloud_bag.parent / "new", storage="rosbag1")
