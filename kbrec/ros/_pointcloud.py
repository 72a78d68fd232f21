"""``sensor_msgs/PointCloud2`` to and from arrays: x/y/z (float32 or float64), colour packed in a 4-byte ``rgb`` or
``rgba`` field (float32 or uint32, as PCL and the camera drivers write it) or as ``r``/``g``/``b`` bytes, NaN holes
of organised clouds kept in place, padded points (``point_step``) and rows (``row_step``), either byte order.

Checked here, once: a message whose sizes do not add up raises :class:`MessageError` saying which.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kbrec.ros._errors import MessageError
from kbrec.ros._typestore import header_ns, make_header, typestore

__all__ = ["CloudArrays", "cloud_from_msg", "cloud_to_msg"]

Array = NDArray[np.float64]

# sensor_msgs/PointField datatypes: code -> (numpy kind, bytes)
_TYPES = {1: ("i1", 1), 2: ("u1", 1), 3: ("i2", 2), 4: ("u2", 2), 5: ("i4", 4), 6: ("u4", 4), 7: ("f4", 4), 8: ("f8", 8)}
_NAMES = {1: "int8", 2: "uint8", 3: "int16", 4: "uint16", 5: "int32", 6: "uint32", 7: "float32", 8: "float64"}
_FLOAT32, _UINT8 = 7, 2


@dataclass(frozen=True, kw_only=True)
class CloudArrays:
    """One PointCloud2 frame as arrays.

    Attributes
    ----------
    points : ndarray of shape (height * width, 3)
        In the message's frame, row by row; holes (no return, or any coordinate not finite) are whole NaN rows,
        kept so that an organised cloud keeps its pixel grid.
    colors : ndarray of shape (height * width, 3) or None
        RGB in [0, 1].
    shape : tuple of 2 ints
        (height, width): (1, n) for an unorganised cloud.
    frame_id : str
    stamp : int
        Header stamp, nanoseconds.
    is_dense : bool
        What the message said: True promises no holes.
    """

    points: Array
    colors: Array | None
    shape: tuple[int, int]
    frame_id: str
    stamp: int
    is_dense: bool

    @property
    def organised(self) -> bool:
        return self.shape[0] > 1

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Which points are returns (a hole is a whole row of NaN, so its x tells)."""
        return np.isfinite(self.points[:, 0])


def _field(fields: dict[str, Any], name: str, point_step: int, kinds: tuple[int, ...]) -> tuple[int, int]:
    """(offset, datatype) of a field that must fit inside a point and have one of ``kinds``."""
    f = fields[name]
    datatype, offset, count = int(f.datatype), int(f.offset), int(f.count)
    if datatype not in _TYPES or datatype not in kinds:
        known = " or ".join(_NAMES[k] for k in kinds)
        raise MessageError(f"PointCloud2 field {name!r} has datatype {_NAMES.get(datatype, datatype)}; kbrec reads it "
                           f"as {known}")
    if count != 1:
        raise MessageError(f"PointCloud2 field {name!r} has count {count}; kbrec reads single values")
    if offset < 0 or offset + _TYPES[datatype][1] > point_step:
        raise MessageError(f"PointCloud2 field {name!r} at offset {offset} does not fit in point_step {point_step}")
    return offset, datatype


def _records(msg: Any, layout: dict[str, tuple[int, str]], shape: tuple[int, int]) -> np.ndarray:
    """The points as a structured array of ``layout`` (name -> (offset, numpy type)), padding skipped."""
    h, w = shape
    step, row = int(msg.point_step), int(msg.row_step)
    if row < w * step:
        raise MessageError(f"PointCloud2 row_step {row} is less than width x point_step = {w} x {step}")
    data = np.frombuffer(msg.data, dtype=np.uint8) if isinstance(msg.data, (bytes, bytearray, memoryview)) \
        else np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if data.size < h * row:
        raise MessageError(f"PointCloud2 data holds {data.size} bytes, but height x row_step = {h} x {row} = {h * row}")
    order = ">" if msg.is_bigendian else "<"
    dtype = np.dtype({"names": list(layout), "formats": [order + t for _, t in layout.values()],
                      "offsets": [o for o, _ in layout.values()], "itemsize": step})
    rows = data[: h * row].reshape(h, row)[:, : w * step]
    return np.ascontiguousarray(rows).reshape(-1).view(dtype)


def cloud_from_msg(msg: Any) -> CloudArrays:
    """The points and colours of a ``sensor_msgs/PointCloud2`` message.

    Raises
    ------
    MessageError
        No x, y or z field; a field of an unreadable type or outside ``point_step``; ``row_step`` shorter than a
        row of points; less data than ``height * row_step``.
    """
    fields = {f.name: f for f in msg.fields}
    missing = [c for c in "xyz" if c not in fields]
    if missing:
        raise MessageError(f"PointCloud2 has no {', '.join(missing)} field (its fields: "
                           f"{', '.join(fields) or 'none'}); kbrec needs x, y and z")
    shape = (int(msg.height), int(msg.width))
    step = int(msg.point_step)
    layout: dict[str, tuple[int, str]] = {}
    for c in "xyz":
        offset, datatype = _field(fields, c, step, (_FLOAT32, 8))
        layout[c] = (offset, _TYPES[datatype][0])
    packed = next((n for n in ("rgb", "rgba") if n in fields), None)
    if packed is not None:
        offset, _ = _field(fields, packed, step, (_FLOAT32, 5, 6))
        layout["rgb"] = (offset, "u4")  # the float's four bytes are the colour: read them as an integer
    elif all(c in fields for c in "rgb"):
        for c in "rgb":
            layout[f"_{c}"] = (_field(fields, c, step, (_UINT8,))[0], "u1")
    n = shape[0] * shape[1]
    frame_id, stamp = str(msg.header.frame_id), header_ns(msg.header)
    if n == 0:
        return CloudArrays(points=np.zeros((0, 3)), colors=None, shape=shape, frame_id=frame_id, stamp=stamp,
                           is_dense=bool(msg.is_dense))
    rec = _records(msg, layout, shape)
    points = _columns(rec, ("x", "y", "z"))
    with np.errstate(invalid="ignore", over="ignore"):
        hole = np.flatnonzero(~np.isfinite(points[:, 0] + points[:, 1] + points[:, 2]))  # one bad coordinate: a hole
    points[hole] = np.nan  # by row number: a boolean mask over the rows is several times slower
    colors = None
    if "rgb" in layout:  # 0x00RRGGBB: as little-endian bytes, B G R 0
        colors = _columns(np.ascontiguousarray(rec["rgb"], dtype="<u4").view(_BGR0), ("r", "g", "b"))
        colors *= 1 / 255.0
    elif "_r" in layout:
        colors = _columns(rec, ("_r", "_g", "_b"))
        colors *= 1 / 255.0
    return CloudArrays(points=points, colors=colors, shape=shape, frame_id=frame_id, stamp=stamp,
                       is_dense=bool(msg.is_dense))


_BGR0 = np.dtype({"names": ["b", "g", "r"], "formats": ["u1"] * 3, "offsets": [0, 1, 2], "itemsize": 4})


def _columns(rec: np.ndarray, names: tuple[str, str, str]) -> Array:
    """Three fields of a structured array as the columns of a float (n, 3) array (one pass each, no stacking)."""
    out = np.empty((len(rec), 3))
    for k, name in enumerate(names):
        out[:, k] = rec[name]
    return out


def cloud_to_msg(points: Array, colors: Array | None = None, *, shape: tuple[int, int] | None = None,
                 frame_id: str = "", stamp: int = 0, big_endian: bool = False) -> Any:
    """A ``sensor_msgs/PointCloud2`` of float32 x/y/z (and a packed float32 ``rgb`` field with ``colors``).

    Parameters
    ----------
    points : ndarray of shape (n, 3)
        NaN rows are holes; the message is dense when there are none.
    colors : ndarray of shape (n, 3), optional
        RGB in [0, 1].
    shape : tuple of 2 ints, optional
        (height, width) of an organised cloud; default (1, n).
    frame_id : str, default=""
    stamp : int, default=0
        Nanoseconds.
    big_endian : bool, default=False
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3); got {pts.shape}")
    h, w = shape if shape is not None else (1, len(pts))
    if h * w != len(pts):
        raise ValueError(f"shape {h} x {w} does not hold {len(pts)} points")
    order = ">" if big_endian else "<"
    names, formats = ["x", "y", "z"], [order + "f4"] * 3
    if colors is not None:
        rgb = np.clip(np.round(np.asarray(colors, dtype=np.float64) * 255.0), 0, 255).astype(np.uint32)
        if rgb.shape != pts.shape:
            raise ValueError(f"colors must have shape {pts.shape}; got {rgb.shape}")
        names.append("rgb")
        formats.append(order + "u4")
    rec = np.zeros(len(pts), dtype=np.dtype({"names": names, "formats": formats}))
    for i, c in enumerate("xyz"):
        rec[c] = pts[:, i]
    if colors is not None:
        rec["rgb"] = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    t = typestore().types
    fields = [t["sensor_msgs/msg/PointField"](name=name, offset=4 * i, datatype=_FLOAT32, count=1)
              for i, name in enumerate(names)]
    step = rec.dtype.itemsize
    return t["sensor_msgs/msg/PointCloud2"](
        header=make_header(frame_id, stamp), height=h, width=w, fields=fields, is_bigendian=big_endian,
        point_step=step, row_step=step * w, data=rec.view(np.uint8).copy(), is_dense=bool(np.isfinite(pts).all()))
