"""PointCloud2 to arrays and back: organised clouds with NaN holes, colour packed every way drivers pack it, padding,
byte order, and the malformed messages that must be refused with a reason."""

from __future__ import annotations

import numpy as np
import pytest

from kbrec.ros import POINTCLOUD2, MessageError, cloud_from_msg, cloud_to_msg, make_header, typestore


def through_cdr(msg):
    """The message as a bag holds it: serialised and read back."""
    store = typestore()
    return store.deserialize_cdr(store.serialize_cdr(msg, POINTCLOUD2), POINTCLOUD2)


@pytest.fixture
def grid():
    """A 6x8 organised cloud with a hole pattern (NaN rows) and colours."""
    rng = np.random.default_rng(0)
    points = rng.uniform(-2, 2, (48, 3))
    points[[0, 5, 17, 47]] = np.nan
    return points, rng.random((48, 3))


def hand_made(fields, records: np.ndarray, *, height: int, width: int, row_pad: int = 0, big: bool = False):
    """A PointCloud2 from a structured array, with ``row_pad`` bytes of padding after each row."""
    t = typestore().types
    step = records.dtype.itemsize
    rows = records.view(np.uint8).reshape(height, width * step)
    data = np.concatenate([rows, np.zeros((height, row_pad), np.uint8)], axis=1).reshape(-1)
    return t["sensor_msgs/msg/PointCloud2"](
        header=make_header("cam", 7), height=height, width=width,
        fields=[t["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=d, count=1) for n, o, d in fields],
        is_bigendian=big, point_step=step, row_step=width * step + row_pad, data=data, is_dense=False)


@pytest.mark.parametrize("big_endian", [False, True])
@pytest.mark.parametrize("with_colour", [True, False])
def test_an_organised_cloud_with_holes_comes_back_as_it_went(grid, big_endian, with_colour) -> None:
    points, colors = grid
    msg = cloud_to_msg(points, colors if with_colour else None, shape=(6, 8), frame_id="camera_optical_frame",
                       stamp=1_700_000_000_123_456_789, big_endian=big_endian)
    assert not msg.is_dense and msg.point_step == (16 if with_colour else 12) and msg.row_step == 8 * msg.point_step
    back = cloud_from_msg(through_cdr(msg))
    assert back.shape == (6, 8) and back.organised and not back.is_dense
    assert back.frame_id == "camera_optical_frame" and back.stamp == 1_700_000_000_123_456_789
    holes = ~np.isfinite(points).all(axis=1)
    assert np.array_equal(~back.valid, holes)  # the holes stay where they were: the pixel grid is kept
    np.testing.assert_allclose(back.points[~holes], points[~holes], atol=1e-6)  # float32
    if with_colour:
        np.testing.assert_allclose(back.colors, np.round(colors * 255) / 255, atol=1e-12)
    else:
        assert back.colors is None


def test_a_dense_unorganised_cloud_says_so() -> None:
    msg = cloud_to_msg(np.ones((5, 3)))
    back = cloud_from_msg(msg)
    assert msg.is_dense and back.is_dense and back.shape == (1, 5) and not back.organised


@pytest.mark.parametrize("rgb_type, datatype", [("<u4", 6), ("<f4", 7)])
def test_packed_rgb_as_uint32_or_float_and_padding(rgb_type, datatype) -> None:
    """The layout of the RealSense and Kinect drivers: x y z, 4 bytes of padding, rgb, 12 more bytes (32-byte points),
    plus padding at the end of each row."""
    dtype = np.dtype({"names": ["x", "y", "z", "rgb"], "formats": ["<f4"] * 3 + ["<u4"], "offsets": [0, 4, 8, 16],
                      "itemsize": 32})
    rec = np.zeros(6, dtype)
    rec["x"], rec["y"], rec["z"] = np.arange(6), -np.arange(6), 0.5
    rec["rgb"] = (np.array([255, 0, 10, 20, 30, 40]) << 16) | (np.array([0, 255, 11, 21, 31, 41]) << 8) | 7
    msg = hand_made([("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("rgb", 16, datatype)], rec, height=2, width=3, row_pad=5)
    back = cloud_from_msg(through_cdr(msg))
    np.testing.assert_allclose(back.points[:, 0], np.arange(6))
    np.testing.assert_allclose(back.colors[0], [1.0, 0.0, 7 / 255])
    np.testing.assert_allclose(back.colors[1], [0.0, 1.0, 7 / 255])


def test_big_endian_float64_points_and_rgba() -> None:
    dtype = np.dtype({"names": ["x", "y", "z", "rgba"], "formats": [">f8"] * 3 + [">u4"], "offsets": [0, 8, 16, 24],
                      "itemsize": 28})
    rec = np.zeros(4, dtype)
    rec["x"], rec["y"], rec["z"] = 1.25, 2.5, np.array([1.0, np.nan, 3.0, 4.0])
    rec["rgba"] = (200 << 24) | (10 << 16) | (20 << 8) | 30  # alpha in the top byte is ignored
    back = cloud_from_msg(hand_made([("x", 0, 8), ("y", 8, 8), ("z", 16, 8), ("rgba", 24, 6)], rec, height=1, width=4,
                                    big=True))
    assert np.isnan(back.points[1]).all() and back.valid.sum() == 3  # a NaN z makes the whole point a hole
    np.testing.assert_allclose(back.points[0], [1.25, 2.5, 1.0])
    np.testing.assert_allclose(back.colors[0], [10 / 255, 20 / 255, 30 / 255])


def test_separate_colour_bytes() -> None:
    dtype = np.dtype({"names": ["x", "y", "z", "r", "g", "b"], "formats": ["<f4"] * 3 + ["u1"] * 3,
                      "offsets": [0, 4, 8, 12, 13, 14], "itemsize": 16})
    rec = np.zeros(2, dtype)
    rec["r"], rec["g"], rec["b"] = [255, 0], [0, 51], [102, 0]
    back = cloud_from_msg(hand_made([("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("r", 12, 2), ("g", 13, 2), ("b", 14, 2)],
                                    rec, height=1, width=2))
    np.testing.assert_allclose(back.colors, [[1.0, 0.0, 0.4], [0.0, 0.2, 0.0]])


def _xyz(n: int = 4) -> np.ndarray:
    return np.zeros(n, np.dtype({"names": ["x", "y", "z"], "formats": ["<f4"] * 3}))


@pytest.mark.parametrize("change, message", [
    (lambda m: m.fields.pop(), "PointCloud2 has no z field (its fields: x, y); kbrec needs x, y and z"),
    (lambda m: setattr(m, "data", m.data[:-1]), "data holds 47 bytes, but height x row_step = 1 x 48 = 48"),
    (lambda m: setattr(m, "row_step", 20), "row_step 20 is less than width x point_step = 4 x 12"),
    (lambda m: setattr(m.fields[2], "offset", 10), "field 'z' at offset 10 does not fit in point_step 12"),
    (lambda m: setattr(m.fields[0], "datatype", 5), "field 'x' has datatype int32; kbrec reads it as float32 or float64"),
    (lambda m: setattr(m.fields[1], "count", 3), "field 'y' has count 3"),
])
def test_malformed_clouds_are_refused_with_the_reason(change, message) -> None:
    msg = hand_made([("x", 0, 7), ("y", 4, 7), ("z", 8, 7)], _xyz(), height=1, width=4)
    change(msg)
    with pytest.raises(MessageError, match=message.replace("(", r"\(").replace(")", r"\)")):
        cloud_from_msg(msg)


def test_an_empty_cloud_is_empty_not_an_error() -> None:
    back = cloud_from_msg(cloud_to_msg(np.zeros((0, 3))))
    assert back.points.shape == (0, 3) and back.colors is None
