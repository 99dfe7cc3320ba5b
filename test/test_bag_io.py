"""Bag I/O: bit-exact round trips in every format, foreign bags, damaged bags, image encodings."""

from __future__ import annotations

from pathlib import Path
import struct
from types import SimpleNamespace

import numpy as np
import pytest

from feature_localizer.core.camera_model import CameraModel
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.io.bag_reader import BagNotFoundError, BagReader
from feature_localizer.io.bag_recovery import BagDamagedError
from feature_localizer.io.bag_writer import BagWriteError, BagWriter
from feature_localizer.io.image_messages import (
    compressed_to_array,
    image_to_array,
    ImageEncodingError,
    to_opencv,
)
from feature_localizer.io.pose_messages import pose_of_message, stamp_seconds

CAMERA = CameraModel.pinhole(64, 48, 50.0, 51.0, 31.5, 23.5, 'radtan',
                             [-0.28, 0.07, 0.0002, 1.8e-5], 'cam0')
rng = np.random.default_rng(7)
IMAGES = {
    'mono8': rng.integers(0, 256, (48, 64), dtype=np.uint8),
    'mono16': rng.integers(0, 65536, (48, 64), dtype=np.uint16),
    'rgb8': rng.integers(0, 256, (48, 64, 3), dtype=np.uint8),
    'bgr8': rng.integers(0, 256, (48, 64, 3), dtype=np.uint8),
}
POSE = RigidTransform.from_pose([1.5, -0.25, 2.0], [0.1, -0.2, 0.3, 0.9])


def bag_path(folder: Path, bag_format: str) -> Path:
    return folder / ('flight.bag' if bag_format == 'ros1' else 'flight')


def write_sample_bag(path: Path, bag_format: str, frames: int = 3) -> None:
    """Every kind of message the package writes, ``frames`` times, 50 ms apart."""
    with BagWriter(path, bag_format) as bag:
        for i in range(frames):
            stamp = 1_700_000_000_000_000_000 + i * 50_000_000 + 123
            for encoding, image in IMAGES.items():
                bag.write(f'/cam/{encoding}', stamp,
                          bag.build.image(stamp, f'frame_{encoding}', image, encoding))
            bag.write('/cam/compressed', stamp,
                      bag.build.compressed_image(stamp, 'frame_png', IMAGES['bgr8']))
            bag.write('/cam/camera_info', stamp, bag.build.camera_info(stamp, 'cam0', CAMERA))
            bag.write('/vicon/pose', stamp + 1, bag.build.pose_stamped(stamp + 1, 'mocap', POSE))
            bag.write('/vicon/transform', stamp + 2,
                      bag.build.transform_stamped(stamp + 2, 'mocap', 'mav', POSE))


@pytest.mark.parametrize('bag_format', ['mcap', 'sqlite3', 'ros1'])
def test_round_trip_is_bit_exact_for_images_stamps_frame_ids_and_poses(tmp_path, bag_format):
    path = bag_path(tmp_path, bag_format)
    write_sample_bag(path, bag_format)
    with BagReader(path) as bag:
        assert bag.damage is None
        assert {name: info.count for name, info in bag.topics.items()} == {
            **{f'/cam/{e}': 3 for e in IMAGES}, '/cam/compressed': 3, '/cam/camera_info': 3,
            '/vicon/pose': 3, '/vicon/transform': 3}
        assert bag.start_time_ns == 1_700_000_000_000_000_123
        items = list(bag.messages())
    assert [item.timestamp_ns for item in items] == sorted(item.timestamp_ns for item in items)
    by_topic: dict[str, list] = {}
    for item in items:
        by_topic.setdefault(item.topic, []).append(item)
    for encoding, image in IMAGES.items():
        for i, item in enumerate(by_topic[f'/cam/{encoding}']):
            msg = item.message
            assert msg.header.frame_id == f'frame_{encoding}'
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (
                1_700_000_000, i * 50_000_000 + 123)
            assert msg.encoding == encoding
            decoded = image_to_array(msg)
            assert decoded.dtype == image.dtype and np.array_equal(decoded, image)
    png = by_topic['/cam/compressed'][0].message
    assert png.format == 'png' and np.array_equal(compressed_to_array(png), IMAGES['bgr8'])
    info = by_topic['/cam/camera_info'][0].message
    k = info.K if bag_format == 'ros1' else info.k
    assert np.array_equal(np.asarray(k).reshape(3, 3), CAMERA.K)
    for topic, extra_ns in (('/vicon/pose', 1), ('/vicon/transform', 2)):
        msg = by_topic[topic][1].message
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (
            1_700_000_000, 50_000_123 + extra_ns)
        assert msg.header.frame_id == 'mocap'
        _, T = pose_of_message(msg)
        assert np.array_equal(T.t, POSE.t)
        assert np.allclose(T.R, POSE.R, atol=1e-15)


def test_writer_refuses_to_overwrite_and_to_change_a_topics_type(tmp_path):
    path = tmp_path / 'bag'
    with BagWriter(path) as bag:
        bag.write('/a', 1, bag.build.pose_stamped(1, 'mocap', POSE))
        with pytest.raises(BagWriteError, match='holds geometry_msgs/msg/PoseStamped'):
            bag.write('/a', 2, bag.build.camera_info(2, 'cam0', CAMERA))
    with pytest.raises(BagWriteError, match='exists already'):
        BagWriter(path)
    with pytest.raises(BagWriteError, match='unknown bag format'):
        BagWriter(tmp_path / 'other', 'rosbag3')


def test_ros1_bag_written_by_rosbags_itself_is_read(tmp_path):
    """A bag from another writer: rosbags' own ROS 1 writer and Noetic types, not ours."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS1_NOETIC)
    Image, Header, Time = (store.types['sensor_msgs/msg/Image'],
                           store.types['std_msgs/msg/Header'],
                           store.types['builtin_interfaces/msg/Time'])
    image = IMAGES['rgb8']
    path = tmp_path / 'foreign.bag'
    with Writer(path) as writer:
        connection = writer.add_connection('/camera/image', Image.__msgtype__, typestore=store)
        for i in range(4):
            msg = Image(header=Header(seq=i, stamp=Time(sec=10 + i, nanosec=5), frame_id='cam'),
                        height=48, width=64, encoding='rgb8', is_bigendian=0, step=64 * 3,
                        data=image.reshape(-1) + np.uint8(i))
            writer.write(connection, (10 + i) * 10**9 + 5,
                         store.serialize_ros1(msg, Image.__msgtype__))
    with BagReader(path) as bag:
        assert bag.topics['/camera/image'].count == 4
        frames = list(bag.messages())
    assert [stamp_seconds(f.message.header) for f in frames] == pytest.approx(
        [10 + i + 5e-9 for i in range(4)])
    assert np.array_equal(image_to_array(frames[2].message), image + np.uint8(2))
    # original colours for OpenCV: rgb8 becomes BGR
    assert np.array_equal(to_opencv(frames[0].message), image[:, :, ::-1])


def test_ros2_mcap_bag_written_by_rosbags_itself_is_read(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_HUMBLE)
    msgtype = 'geometry_msgs/msg/TransformStamped'
    types = store.types
    path = tmp_path / 'foreign'
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/tf_mocap', msgtype, typestore=store)
        for i in range(5):
            msg = types[msgtype](
                header=types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](sec=i, nanosec=0),
                    frame_id='mocap'),
                child_frame_id='mav',
                transform=types['geometry_msgs/msg/Transform'](
                    translation=types['geometry_msgs/msg/Vector3'](x=float(i), y=0.0, z=1.0),
                    rotation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0,
                                                                    w=1.0)))
            writer.write(connection, i * 10**9, store.serialize_cdr(msg, msgtype))
    with BagReader(path) as bag:
        poses = [pose_of_message(item.message) for item in bag.messages(['/tf_mocap'])]
    assert [stamp for stamp, _ in poses] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert [T.t[0] for _, T in poses] == [0.0, 1.0, 2.0, 3.0, 4.0]


def frames_of(path: Path) -> list:
    with BagReader(path) as bag:
        return [image_to_array(item.message) for item in bag.messages(['/cam/mono8'])]


@pytest.mark.parametrize('bag_format', ['mcap', 'sqlite3', 'ros1'])
def test_truncated_bag_names_file_and_offset_and_keeps_what_comes_before(tmp_path, bag_format):
    path = bag_path(tmp_path, bag_format)
    write_sample_bag(path, bag_format, frames=40)
    originals = frames_of(path)
    storage = BagReader(path).storage
    data = storage.read_bytes()
    storage.write_bytes(data[:int(len(data) * 0.55)])

    with BagReader(path) as bag:
        assert bag.damage is not None  # found when listing the topics
        readable = []
        with pytest.raises(BagDamagedError) as raised:
            for item in bag.messages(['/cam/mono8']):
                readable.append(image_to_array(item.message))
    message = str(raised.value)
    assert str(storage) in message and 'byte ' in message and 'cut short' in message
    # roughly the first half survives, each message exactly as written
    assert 10 <= len(readable) < 40
    for got, original in zip(readable, originals, strict=False):
        assert np.array_equal(got, original)

    with BagReader(path) as bag:  # or stop quietly and look at the damage afterwards
        assert len(list(bag.messages(['/cam/mono8'], strict=False))) == len(readable)
        assert bag.damage is not None and bag.damage.path == storage


def mcap_chunk_offsets(data: bytes) -> list[int]:
    """Offsets of the chunk records of an MCAP file (opcode 0x06), walking its records."""
    at, chunks = 8, []
    while at < len(data) and data[at] != 0x0F:  # up to DataEnd
        if data[at] == 0x06:
            chunks.append(at)
        at += 9 + struct.unpack_from('<Q', data, at + 1)[0]
    return chunks


def test_a_broken_record_inside_an_mcap_chunk_is_reported_at_the_chunks_offset(tmp_path):
    """Corrupt the length of the first message record of the last chunk."""
    path = tmp_path / 'flight'
    write_sample_bag(path, 'mcap', frames=40)
    storage = BagReader(path).storage
    data = bytearray(storage.read_bytes())
    chunk = mcap_chunk_offsets(bytes(data))[-1]
    header = chunk + 9 + 8 + 8 + 8 + 4            # opcode, length, times, size, crc
    compression = struct.unpack_from('<I', data, header)[0]
    first_record = header + 4 + compression + 8   # compression string, records length
    data[first_record + 1:first_record + 9] = struct.pack('<Q', 2**40)
    storage.write_bytes(bytes(data))
    with BagReader(path) as bag, pytest.raises(BagDamagedError) as raised:
        for _ in bag.messages():
            pass
    assert str(raised.value).startswith(f'{storage}: byte {chunk}: record of 1099511627776 ')


def test_missing_bag_and_non_bag_file_are_clear_errors(tmp_path):
    with pytest.raises(BagNotFoundError, match='no such bag'):
        BagReader(tmp_path / 'nothing')
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'this is not a bag at all')
    # refused when opened: nothing in it is readable, so it is no bag (and is named as such)
    with pytest.raises(BagDamagedError, match=f'{junk}: byte 0: not an MCAP file'):
        BagReader(junk).__enter__()
    empty = tmp_path / 'empty.bag'
    empty.write_bytes(b'')
    with pytest.raises(BagDamagedError, match=f'{empty}: byte 0: not a ROS 1 bag'):
        BagReader(empty).__enter__()


def test_rows_are_read_step_bytes_apart_and_big_endian_pixels_are_swapped():
    """A message from another driver: padded rows and a big-endian mono16 image."""
    image = IMAGES['mono16'][:5, :7]
    padded = np.zeros((5, 7 * 2 + 6), np.uint8)
    padded[:, :14] = image.astype('>u2').view(np.uint8).reshape(5, 14)
    msg = SimpleNamespace(height=5, width=7, encoding='mono16', is_bigendian=1, step=20,
                          data=padded.reshape(-1))
    decoded = image_to_array(msg)
    assert decoded.dtype == np.uint16 and np.array_equal(decoded, image)


@pytest.mark.parametrize(('fields', 'complaint'), [
    ({'encoding': '32FC1'}, 'unsupported image encoding'),
    ({'step': 10}, 'shorter than a row'),
    ({'data': np.zeros(60, np.uint8)}, 'bytes of data for'),
])
def test_malformed_image_messages_are_refused_with_the_reason(fields, complaint):
    msg = SimpleNamespace(height=5, width=7, encoding='mono16', is_bigendian=0, step=14,
                          data=np.zeros(70, np.uint8))
    for key, value in fields.items():
        setattr(msg, key, value)
    with pytest.raises(ImageEncodingError, match=complaint):
        image_to_array(msg)
