"""Point clouds as plain arrays, and reading them with open3d: PLY, PCD, XYZ(RGB) files and RGB-D frames.

A :class:`Cloud` may carry per-point ground truth (``truth``: index of the scene object a point belongs to, -1 for
background) when it was rendered from a synthetic scene; PLY files written by kbrec keep it as a ``truth``
vertex property.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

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
    grid : tuple of (rows, columns) or None
        For an organised cloud (one point per pixel of a depth camera, NaN where there was no return, as Kinect
        and RealSense drivers write them): the image's shape, with ``points`` in row-major pixel order.
    """

    points: Array
    colors: Array | None = None
    truth: NDArray[np.int64] | None = None
    source: str = "<cloud>"
    grid: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        if self.grid is not None and self.grid[0] * self.grid[1] != len(self.points):
            raise CloudError(f"{self.source}: an organised cloud of {self.grid[0]}x{self.grid[1]} pixels needs "
                             f"{self.grid[0] * self.grid[1]} points; it has {len(self.points)}")

    def __len__(self) -> int:
        return len(self.points)

    def take(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> Cloud:
        """The points at ``index`` (with their colours and truth; no longer organised).

        Rows are gathered with ``np.take``: three to four times faster than fancy or boolean indexing of an (n, 3)
        array, which matters on a 640x480 frame."""
        index = np.asarray(index)
        if index.dtype == bool:
            if index.shape != (len(self.points),):
                raise IndexError(f"{self.source}: a mask of {index.shape} for {len(self.points)} points")
            index = np.flatnonzero(index)
        return Cloud(np.take(self.points, index, axis=0), None if self.colors is None else np.take(self.colors, index, axis=0),
                     None if self.truth is None else np.take(self.truth, index), self.source)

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
    if path.suffix.lower() == ".ply":
        with open(path, "rb") as fh:
            magic = fh.readline(64).strip()
        if not magic:
            raise CloudError(f"{path}: no points could be read; the file is empty")
        if magic != b"ply":  # open3d's RPly would print "wrong magic number" on its own
            raise CloudError(f"{path}: not a PLY file (it does not begin with the line 'ply'); give a PLY, PCD or XYZ "
                             "file, named for its format")
    problem = _incomplete(path)
    if problem:
        raise CloudError(f"{path}: {problem}; the file is truncated or its header is wrong (write it again)")
    try:
        with _quiet_open3d():
            if path.suffix.lower() == ".ply":  # the tensor reader, for kbrec's own "truth" vertex property
                tpc = o3d.t.io.read_point_cloud(str(path))
                fields = {k: tpc.point[k].numpy() for k in ("positions", "colors", "truth") if k in tpc.point}
            else:
                # The legacy reader: open3d 0.20's tensor reader corrupts the heap on some damaged XYZ files (a NUL
                # byte inside a line) and has open crash reports for PCD files (isl-org/Open3D#6062, #6437).
                pc = o3d.io.read_point_cloud(str(path))
                fields = {"positions": np.asarray(pc.points)}
                if pc.has_colors():
                    fields["colors"] = np.asarray(pc.colors)
    except (RuntimeError, MemoryError) as exc:  # malformed headers, failed allocations
        raise CloudError(f"{path}: open3d cannot read it as a {path.suffix} file ({_open3d_message(exc)})") from None
    if len(fields.get("positions", ())) == 0:
        raise CloudError(f"{path}: no points could be read; the file is empty or not a valid {path.suffix} file")
    points = fields["positions"].astype(np.float64)
    colors = fields["colors"].astype(np.float64) if "colors" in fields else None
    if colors is not None and colors.max(initial=0.0) > 1.0:
        colors = colors / 255.0
    truth = None
    if "truth" in fields:
        raw = fields["truth"].reshape(-1)
        if raw.dtype.kind == "f" and not (np.isfinite(raw).all() and np.all(raw == np.round(raw)) and np.abs(raw).max(initial=0) < 2**62):
            raise CloudError(f"{path}: the 'truth' vertex property must hold integer object indices (-1 for background)")
        truth = raw.astype(np.int64)
    return Cloud(points, colors, truth, str(path), _pcd_grid(path, len(points)))


def _pcd_grid(path: Path, n_points: int) -> tuple[int, int] | None:
    """(HEIGHT, WIDTH) of an organised PCD file (HEIGHT > 1 and one point per pixel), else None."""
    if path.suffix.lower() != ".pcd":
        return None
    with open(path, "rb") as fh:
        header, _ = _header(fh, b"DATA")
    data = {w[0]: w[1:] for w in header or () if w}
    width, height = (_count(data[k][0]) if data.get(k) else None for k in (b"WIDTH", b"HEIGHT"))
    if width and height and height > 1 and width * height == n_points:
        return height, width
    return None


def _open3d_message(exc: Exception) -> str:
    """open3d's error text without its colour codes and C++ source location."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    text = re.sub(r"\[Open3D Error\] \(.*?\) \S+:\d+: ", "", text).strip()
    return text.splitlines()[0][:200] if text else type(exc).__name__


_PLY_TYPES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
              "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8}


def _incomplete(path: Path) -> str | None:
    """Why a PLY or PCD file cannot hold the points its header declares, or None (also for other formats, and for
    PLY headers this check does not understand: open3d judges those). open3d fills points missing from a truncated
    file with zeros, and allocates what a header declares (a damaged PCD header made it take 21 GB), so headers
    are checked here first."""
    suffix = path.suffix.lower()
    with open(path, "rb") as fh:
        if suffix == ".ply":
            if fh.readline(64).strip() != b"ply":
                return None  # read_cloud refuses it first
            header, stop = _header(fh, b"end_header")
        elif suffix == ".pcd":
            header, stop = _header(fh, b"DATA")
        else:
            return None
        if header is None:
            return f"the header has no {stop.decode()} line"
        size = path.stat().st_size - fh.tell()
        if suffix == ".ply":
            return _ply_incomplete(header, fh, size)
        return _pcd_incomplete({w[0]: w[1:] for w in header if w and not w[0].startswith(b"#")}, fh, size)


def _header(fh: BinaryIO, last: bytes) -> tuple[list[list[bytes]] | None, bytes]:
    """Header lines as lists of words, up to and including the line starting with ``last`` (None when missing)."""
    lines: list[list[bytes]] = []
    for _ in range(10_000):
        line = fh.readline(4096)
        if not line:
            break
        words = line.split()
        lines.append(words)
        if words and words[0] == last:
            return lines, last
    return None, last


def _count(word: bytes) -> int | None:
    try:
        value = int(word)
    except ValueError:
        return None
    return value if value >= 0 else None


def _data_lines(fh: BinaryIO, needed: int, fields: int | None) -> str | None:
    """Why ``fh`` does not go on with ``needed`` non-empty lines, the last of them with at least ``fields`` numbers
    (None: not checked), or None."""
    found, last = 0, b""
    for line in fh:
        if line.strip():
            found, last = found + 1, line
            if found >= needed:
                break
    if found < needed:
        return f"only {found} data lines follow it"
    if fields is not None and needed and len(last.split()) < fields:
        return "its last data line is cut short"
    return None


def _ply_incomplete(header: list[list[bytes]], fh: BinaryIO, size: int) -> str | None:
    fmt = next((w[1] for w in header if len(w) >= 2 and w[0] == b"format"), None)
    elements: list[tuple[bytes, int, list[int | None]]] = []
    for words in header:
        if len(words) >= 3 and words[0] == b"element":
            count = _count(words[2])
            if count is None:
                return f"element {words[1].decode(errors='replace')!r} has the count {words[2].decode(errors='replace')!r}"
            elements.append((words[1], count, []))
        elif len(words) >= 3 and words[0] == b"property" and elements:
            elements[-1][2].append(None if words[1] == b"list" else _PLY_TYPES.get(words[1].decode(errors="replace")))
    if not any(name == b"vertex" for name, _, _ in elements):
        return None
    if sum(count for _, count, _ in elements) > size:  # every row takes a byte at least
        return f"the header declares {sum(count for _, count, _ in elements)} rows of data, but only {size} bytes follow it"
    needed = 0
    for name, count, sizes in elements:  # everything up to the vertices must be there
        if fmt == b"ascii":
            needed += count
        elif None in sizes or not sizes:
            return None  # variable-size rows before the vertices: cannot tell from the header
        else:
            needed += count * sum(sizes)  # type: ignore[arg-type]
        if name == b"vertex":
            break
    vertices, sizes = next((count, sizes) for name, count, sizes in elements if name == b"vertex")
    if fmt == b"ascii":
        short = _data_lines(fh, needed, None if None in sizes else len(sizes))
        if short:
            return f"the header declares {vertices} vertices, but {short}"
    elif fmt in (b"binary_little_endian", b"binary_big_endian") and size < needed:
        return f"the header declares {vertices} vertices ({needed} bytes), but only {size} bytes follow it"
    return None


_PCD_SIZES = {b"1", b"2", b"4", b"8"}


def _pcd_incomplete(data: dict[bytes, list[bytes]], fh: BinaryIO, size: int) -> str | None:
    fields = data.get(b"FIELDS", [])
    sizes, types = data.get(b"SIZE", []), data.get(b"TYPE", [])
    counts = data.get(b"COUNT", [b"1"] * len(fields))
    width, height = (_count(data[k][0]) if data.get(k) else None for k in (b"WIDTH", b"HEIGHT"))
    if not fields or not (len(sizes) == len(types) == len(counts) == len(fields)) or width is None or height is None:
        return "the header lacks FIELDS, SIZE, TYPE, WIDTH or HEIGHT, or their entries do not match in number"
    repeat = [_count(c) for c in counts]
    if not set(sizes) <= _PCD_SIZES or not set(types) <= {b"F", b"I", b"U"} or None in repeat or 0 in repeat:
        return "the header has a SIZE, TYPE or COUNT that is not one of 1, 2, 4, 8 / F, I, U / a positive count"
    points = _count(data[b"POINTS"][0]) if data.get(b"POINTS") else width * height
    if points is None or points != width * height:
        return f"the header declares {data[b'POINTS'][0].decode(errors='replace')} points, not WIDTH x HEIGHT = {width * height}"
    point_size = sum(int(a) * c for a, c in zip(sizes, repeat))  # type: ignore[operator]
    kind = data[b"DATA"][0] if data.get(b"DATA") else b""
    if kind == b"ascii":
        short = _data_lines(fh, points, sum(repeat))  # type: ignore[arg-type]
        if short:
            return f"the header declares {points} points, but {short}"
    elif kind == b"binary":
        if size < points * point_size:
            return f"the header declares {points} points ({points * point_size} bytes), but only {size} bytes follow it"
    elif kind == b"binary_compressed":
        head = fh.read(8)
        if len(head) < 8:
            return "the compressed data has no size header"
        compressed, raw = int.from_bytes(head[:4], "little"), int.from_bytes(head[4:], "little")
        # LZF expands at most about 100-fold; a larger claim is a damaged header (open3d would allocate it)
        if size - 8 < compressed or raw != points * point_size or raw > 128 * compressed + 4096:
            return f"the header declares {points} points, but the compressed data is short or of another size"
    else:
        return f"DATA {kind.decode(errors='replace')!r} is not ascii, binary or binary_compressed"
    return None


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
        with open(tmp, "rb") as written:  # on disk before the rename, as atomic_write does for kbrec's own files
            os.fsync(written.fileno())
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
        pc = o3d.geometry.PointCloud.create_from_rgbd_image(rgbd, cam, project_valid_depth_only=False)
        colors = np.asarray(pc.colors)
    else:
        pc = o3d.geometry.PointCloud.create_from_depth_image(d, cam, depth_scale=depth_scale, depth_trunc=depth_trunc,
                                                             project_valid_depth_only=False)
        colors = None
    points = np.asarray(pc.points)
    if not np.isfinite(points).all(axis=1).any():
        raise CloudError(f"{depth}: the depth image has no valid returns (all zero or beyond {depth_trunc} m)")
    grid = (h, w) if len(points) == h * w else None  # one point per pixel, NaN where there was no return
    return Cloud(points.copy(), None if colors is None else colors.copy(), None, str(depth), grid)
