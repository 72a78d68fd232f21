"""What goes wrong with ROS 2 input: a message that cannot be converted, a bag that cannot be used."""

from __future__ import annotations

from kbrec._errors import KbrecError

__all__ = ["MessageError", "BagError"]


class MessageError(KbrecError, ValueError):
    """A ROS message cannot be converted: a PointCloud2 without x/y/z or with sizes that do not add up, a zero
    quaternion in a transform. The message says what is wrong with it; :class:`BagError` adds where it was."""


class BagError(KbrecError, ValueError):
    """A bag cannot be used as asked: not a rosbag2 bag, a topic it lacks or of another type, a message that does
    not decode or convert, an output bag that already exists. Names the file, the topic and what to do; the input
    bag is never changed, and no output bag is left behind."""
