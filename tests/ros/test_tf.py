"""tf messages as 4x4 transforms, and the chain from a camera's frame up to the world frame."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec.geometry import rotation_z
from kbrec.ros import MessageError, TransformBuffer, transform_matrix, transforms_from_msg
from tests.ros.bags import BASE_TO_CAMERA, CAMERA_FRAME, static_tf, tf_message


def pose(yaw: float, xyz) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation_z(np.array([yaw]))[0]
    m[:3, 3] = xyz
    return m


def test_a_message_gives_each_edge_with_its_matrix() -> None:
    m = pose(0.7, (1.0, 2.0, 0.0))
    ((parent, child, stamp, matrix),) = transforms_from_msg(tf_message([("/odom", "base_link", m)], 42))
    assert (parent, child, stamp) == ("odom", "base_link", 42)  # a ROS 1 style "/odom" is "odom"
    np.testing.assert_allclose(matrix, m, atol=1e-12)


def test_the_chain_from_the_camera_to_map_and_back() -> None:
    buffer = TransformBuffer()
    odom, base = pose(0.3, (5.0, -1.0, 0.0)), pose(-1.2, (0.5, 0.25, 0.0))
    buffer.add(static_tf(0))
    buffer.add(tf_message([("map", "odom", odom), ("odom", "base_link", base)], 1))
    expected = odom @ base @ BASE_TO_CAMERA
    np.testing.assert_allclose(buffer.lookup("map", CAMERA_FRAME), expected, atol=1e-9)
    np.testing.assert_allclose(buffer.lookup(CAMERA_FRAME, "map"), np.linalg.inv(expected), atol=1e-9)
    np.testing.assert_allclose(buffer.lookup("odom", CAMERA_FRAME), base @ BASE_TO_CAMERA, atol=1e-9)
    assert buffer.world_frame() == "map" and buffer.world_frame("odom") == "odom"
    # The latest transform of an edge wins (no interpolation).
    buffer.add(tf_message([("odom", "base_link", np.eye(4))], 2))
    np.testing.assert_allclose(buffer.lookup("map", CAMERA_FRAME), odom @ BASE_TO_CAMERA, atol=1e-9)


def test_frames_that_are_not_connected_have_no_transform() -> None:
    buffer = TransformBuffer()
    buffer.add(static_tf(0))
    assert buffer.lookup("map", CAMERA_FRAME) is None  # base_link is not under map yet
    assert buffer.lookup("map", "nowhere") is None
    assert buffer.world_frame() is None
    np.testing.assert_allclose(buffer.lookup("nowhere", "nowhere"), np.eye(4))


def test_only_odom_makes_odom_the_world() -> None:
    buffer = TransformBuffer()
    buffer.add(tf_message([("odom", "base_link", np.eye(4))], 0))
    assert buffer.world_frame() == "odom"


@pytest.mark.parametrize("rotation", [(0.0, 0.0, 0.0, 0.0), (np.nan, 0.0, 0.0, 1.0)])
def test_a_transform_that_is_not_a_pose_is_refused(rotation) -> None:
    with pytest.raises(MessageError, match="is not a pose"):
        transform_matrix((0.0, 0.0, 0.0), rotation)


def test_an_unnormalised_quaternion_is_normalised() -> None:
    m = transform_matrix((1.0, 2.0, 3.0), (0.0, 0.0, 2.0, 2.0))
    np.testing.assert_allclose(m[:3, :3], rotation_z(np.array([np.pi / 2]))[0], atol=1e-12)


def test_a_lookup_at_a_time_interpolates_between_the_transforms_around_it() -> None:
    buffer = TransformBuffer()
    buffer.add(static_tf(0), static=True)
    buffer.add(tf_message([("odom", "base_link", pose(0.0, (0.0, 0.0, 0.0)))], 1_000))
    buffer.add(tf_message([("odom", "base_link", pose(np.pi / 2, (1.0, 2.0, 0.0)))], 3_000))
    np.testing.assert_allclose(buffer.lookup("odom", "base_link", 2_000), pose(np.pi / 4, (0.5, 1.0, 0.0)), atol=1e-9)
    np.testing.assert_allclose(buffer.lookup("odom", "base_link", 2_500), pose(3 * np.pi / 8, (0.75, 1.5, 0.0)),
                               atol=1e-9)
    # before the first and after the last, the nearest (tf2 would refuse to extrapolate); no time: the latest
    np.testing.assert_allclose(buffer.lookup("odom", "base_link", 0), pose(0.0, (0, 0, 0)), atol=1e-9)
    np.testing.assert_allclose(buffer.lookup("odom", "base_link", 9_000), pose(np.pi / 2, (1, 2, 0)), atol=1e-9)
    np.testing.assert_allclose(buffer.lookup("odom", "base_link"), pose(np.pi / 2, (1, 2, 0)), atol=1e-9)
    # a static edge holds at every time; the chain multiplies each edge at the time asked
    np.testing.assert_allclose(buffer.lookup("odom", CAMERA_FRAME, 2_000), pose(np.pi / 4, (0.5, 1.0, 0.0)) @ BASE_TO_CAMERA,
                               atol=1e-9)
    assert buffer.latest == 3_000  # the static edge's stamp does not count


def test_a_re_parented_frame_starts_its_history_again_and_old_transforms_are_forgotten() -> None:
    from kbrec.ros import HISTORY_NS

    buffer = TransformBuffer()
    buffer.add(tf_message([("odom", "base_link", pose(0.0, (0.0, 0.0, 0.0)))], 0))
    buffer.add(tf_message([("map", "base_link", pose(0.0, (5.0, 0.0, 0.0)))], 10))
    assert buffer.lookup("odom", "base_link") is None  # base_link is under map now, and only there
    np.testing.assert_allclose(buffer.lookup("map", "base_link", 0), pose(0.0, (5, 0, 0)), atol=1e-9)
    for k in range(3):
        buffer.add(tf_message([("map", "base_link", pose(0.0, (float(k), 0.0, 0.0)))], k * HISTORY_NS))
    # the transforms older than the newest minus the history are dropped: at time 0 the oldest kept is the nearest
    np.testing.assert_allclose(buffer.lookup("map", "base_link", 0), pose(0.0, (1, 0, 0)), atol=1e-9)
