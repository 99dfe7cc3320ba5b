"""``geometry_msgs/PoseStamped`` read and written directly in its CDR form.

Mocap poses come at 120 Hz or more; decoding each into Python message objects costs more than
everything the nodes then do with it. The layout (OMG CDR, little endian, as ROS 2 carries it):
the 4-byte encapsulation header, ``stamp.sec`` (int32), ``stamp.nanosec`` (uint32),
``frame_id`` (uint32 length with the NUL, the bytes, the NUL), padding to 8 bytes counted from
after the header, then position x, y, z and orientation x, y, z, w (float64).
"""

from __future__ import annotations

from dataclasses import dataclass
import struct

from feature_localizer.core.rigid_transform import RigidTransform

ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR, little endian
_STAMP = struct.Struct('<iI')
_LENGTH = struct.Struct('<I')
_VALUES = struct.Struct('<7d')


@dataclass(frozen=True)
class StampedPose:
    """A PoseStamped's content: stamp, frame, position (x, y, z), quaternion (x, y, z, w)."""

    sec: int
    nanosec: int
    frame_id: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]

    @property
    def stamp_s(self) -> float:
        """Stamp in seconds."""
        return self.sec + self.nanosec * 1e-9

    def transform(self) -> RigidTransform:
        """Return the pose as ``T_frame_body`` (ValueError for NaN or a non-unit quaternion)."""
        return RigidTransform.from_measured_pose(self.position, self.orientation)


def parse_pose_stamped(data: bytes) -> StampedPose:
    """Decode a serialized PoseStamped.

    Raises
    ------
    ValueError
        If the data is not little-endian CDR or is too short.

    """
    if data[:2] != ENCAPSULATION[:2]:
        raise ValueError('not little-endian CDR data')
    try:
        sec, nanosec = _STAMP.unpack_from(data, 4)
        (length,) = _LENGTH.unpack_from(data, 12)
        frame_id = data[16:16 + max(length - 1, 0)].decode()
        x, y, z, qx, qy, qz, qw = _VALUES.unpack_from(data, _values_offset(length))
    except (struct.error, UnicodeDecodeError) as err:
        raise ValueError(f'malformed PoseStamped: {err}') from None
    return StampedPose(sec, nanosec, frame_id, (x, y, z), (qx, qy, qz, qw))


def serialize_pose_stamped(pose: StampedPose) -> bytes:
    """Encode a PoseStamped (the inverse of `parse_pose_stamped`)."""
    name = pose.frame_id.encode() + b'\x00'
    head = ENCAPSULATION + _STAMP.pack(pose.sec, pose.nanosec) + _LENGTH.pack(len(name)) + name
    padding = b'\x00' * (_values_offset(len(name)) - len(head))
    return head + padding + _VALUES.pack(*pose.position, *pose.orientation)


def _values_offset(name_length: int) -> int:
    """Byte offset of the first float64: after the frame id, aligned to 8 after the header."""
    end = 16 + name_length
    return 4 + ((end - 4 + 7) // 8) * 8
