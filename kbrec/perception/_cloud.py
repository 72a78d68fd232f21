"""Point clouds as plain arrays, and reading them with open3d: PLY, PCD, XYZ(RGB) files and RGB-D frames.

A :class:`Cloud` may carry per-point ground truth (``truth``: index of the scene object a point belongs to, -1 for
background) when it was rendered from a synthetic scene; PLY files written by kbrec keep it as a ``truth``
vertex property.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import open3d as o3d
from numpy.typing import NDArray

from kbrec._errors import KbrecError

__all__ = ["Cloud", "CloudError", "read_cloud", "read_rgbd", "write_cloud"]

Array = NDArray[np.float64]
_SUFFIXES = {".ply", ".pcd", ".xyz", ".xyzrgb", ".xyzn", ".pts"}


class CloudError(KbrecError, ValueError):
    """A point cloud cannot be used: unreadable, empty, all NaN, implausibly scaled, or without a floor."""


@dataclass(frozen=True)
class Cloud:
    """``n`` points in metres, optionally with RGB colours in [0, 1] and per-point ground truth.

    Attributes
    ----------
    points : ndarray of shape (n, 3)
    colors : ndarray of shape (n, 3) or None
    truth : ndarray of int, shape (n,) or None
        Index of the scene object each point belongs to (-1 background), for rendered clouds.
    source : str
        Where the cloud came from (file name), used in error messages.
    """

    points: Array
    colors: Array | None = None
    truth: NDArray[np.int64] | None = None
    source: str = "<cloud>"

    def __len__(self) -> int:
        return len(self.points)

    def take(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> Cloud:
        """The points at ``index`` (with their colours and truth)."""
        return Cloud(self.points[index], None if self.colors is None else self.colors[index],
                     None if self.truth is None else self.truth[index], self.source)

    def to_open3d(self) -> o3d.geometry.PointCloud:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(self.points, dtype=np.float64)))
        if self.colors is not None:
            pc.colors = o3d.utility.Vector3dVector(np.ascontiguousarray(self.colors, dtype=np.float64))
        return pc


@contextlib.contextmanager
def _quiet_open3d() -> object:
    level = o3d.utility.get_verbosity_level()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    try:
        yield
    finally:
        o3d.utility.set_verbosity_level(level)


def read_cloud(path: str | Path) -> Cloud:
    """Read a PLY, PCD or XYZ/XYZRGB file with open3d (a ``truth`` PLY property is kept).

    Raises
    ------
    CloudError
        The file is missing, of an unknown type, unreadable, or holds no points.
    """
    path = Path(path)
    if not path.is_file():
        raise CloudError(f"{path}: no such point-cloud file")
    if path.suffix.lower() not in _SUFFIXES:
        raise CloudError(f"{path}: unknown point-cloud type {path.suffix!r}; use .ply, .pcd, .xyz or .xyzrgb "
                         "(or an RGB-D frame with --depth and --intrinsics)")
    with _quiet_open3d():
        tpc = o3d.t.io.read_point_cloud(str(path))
    if "positions" not in tpc.point or len(tpc.point.positions) == 0:
        raise CloudError(f"{path}: no points could be read; the file is empty or not a valid {path.suffix} file")
    points = tpc.point.positions.numpy().astype(np.float64)
    colors = tpc.point.colors.numpy().astype(np.float64) if "colors" in tpc.point else None
    if colors is not None and colors.max(initial=0.0) > 1.0:
        colors = colors / 255.0
    truth = tpc.point.truth.numpy().reshape(-1).astype(np.int64) if "truth" in tpc.point else None
    return Cloud(points, colors, truth, str(path))


def write_cloud(path: str | Path, cloud: Cloud) -> Path:
    """Write a cloud as a binary PLY (atomically), with colours and the ``truth`` property when present."""
    path = Path(path)
    if path.suffix.lower() != ".ply":
        raise CloudError(f"{path}: kbrec writes point clouds as .ply")
    tpc = o3d.t.geometry.PointCloud(o3d.core.Tensor(np.asarray(cloud.points, np.float32)))
    if cloud.colors is not None:
        tpc.point.colors = o3d.core.Tensor(np.asarray(cloud.colors, np.float32))
    if cloud.truth is not None:
        tpc.point.truth = o3d.core.Tensor(np.asarray(cloud.truth, np.int32).reshape(-1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.ply")  # open3d picks the writer by suffix
    try:
        with _quiet_open3d():
            ok = o3d.t.io.write_point_cloud(str(tmp), tpc, write_ascii=False)
        if not ok:
            raise CloudError(f"{path}: open3d could not write the point cloud")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def read_rgbd(depth: str | Path, intrinsics: str | Path | dict[str, float], *, color: str | Path | None = None,
              depth_scale: float = 1000.0, depth_trunc: float = 6.0) -> Cloud:
    """Back-project a depth image (16-bit PNG in millimetres by default) into a cloud in the camera frame.

    Parameters
    ----------
    depth : path
        Depth image; pixel value / ``depth_scale`` is the depth in metres (0 = no return).
    intrinsics : path or dict
        JSON file or dict with ``fx``, ``fy``, ``cx``, ``cy`` (pixels) and optionally ``width``, ``height``.
    color : path, optional
        An RGB image of the same size, registered to the depth image.
    depth_scale : float, default=1000.0
    depth_trunc : float, default=6.0
        Depths beyond this (metres) are dropped.

    The result is in the camera frame (x right, y down, z forward); segmentation levels it on the floor with
    ``up=(0, -1, 0)`` or an explicit transform.
    """
    depth = Path(depth)
    if isinstance(intrinsics, (str, Path)):
        try:
            k = json.loads(Path(intrinsics).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise CloudError(f"{intrinsics}: cannot read camera intrinsics ({exc}); give a JSON object with fx, fy, cx, cy") from None
    else:
        k = dict(intrinsics)
    missing = [key for key in ("fx", "fy", "cx", "cy") if not isinstance(k.get(key), (int, float))]
    if missing:
        raise CloudError(f"{intrinsics if not isinstance(intrinsics, dict) else 'intrinsics'}: missing or non-numeric {', '.join(missing)}")
    if not depth.is_file():
        raise CloudError(f"{depth}: no such depth image")
    with _quiet_open3d():
        d = o3d.io.read_image(str(depth))
        c = o3d.io.read_image(str(color)) if color is not None else None
    d_arr = np.asarray(d)
    if d_arr.size == 0 or d_arr.ndim != 2:
        raise CloudError(f"{depth}: not a single-channel depth image")
    h, w = d_arr.shape
    cam = o3d.camera.PinholeCameraIntrinsic(w, h, float(k["fx"]), float(k["fy"]), float(k["cx"]), float(k["cy"]))
    if c is not None:
        if np.asarray(c).shape[:2] != (h, w):
            raise CloudError(f"{color}: colour image is {np.asarray(c).shape[1]}x{np.asarray(c).shape[0]}, depth is {w}x{h}")
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(c, d, depth_scale=depth_scale, depth_trunc=depth_trunc,
                                                                  convert_rgb_to_intensity=False)
        pc = o3d.geometry.PointCloud.create_from_rgbd_image(rgbd, cam)
        colors = np.asarray(pc.colors)
    else:
        pc = o3d.geometry.PointCloud.create_from_depth_image(d, cam, depth_scale=depth_scale, depth_trunc=depth_trunc)
        colors = None
    points = np.asarray(pc.points)
    if len(points) == 0:
        raise CloudError(f"{depth}: the depth image has no valid returns (all zero or beyond {depth_trunc} m)")
    return Cloud(points.copy(), None if colors is None else colors.copy(), None, str(depth))
