"""Write bags with `rosbags`: ROS 2 MCAP (the default) or sqlite3, and ROS 1.

::

    with BagWriter(path, 'mcap') as bag:
        bag.write('/cam0/image_raw', stamp_ns, bag.build.image(stamp_ns, 'cam0', frame, 'mono8'))

A ROS 2 bag is a directory (``metadata.yaml`` and one storage file); a ROS 1 bag is one
``.bag`` file. The writer refuses to overwrite.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.interfaces import Connection
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer

from feature_localizer.errors import FeatureLocalizerError
from feature_localizer.io.message_builder import MessageBuilder
from feature_localizer.io.typestores import ros1_typestore, ros2_typestore

BAG_FORMATS = ('mcap', 'sqlite3', 'ros1')


class BagWriteError(FeatureLocalizerError):
    """A bag cannot be created or written."""


class BagWriter:
    """A new bag of one of `BAG_FORMATS`; messages come from `build` (or the `typestore`)."""

    def __init__(self, path: str | os.PathLike[str], bag_format: str = 'mcap') -> None:
        if bag_format not in BAG_FORMATS:
            raise BagWriteError(f"unknown bag format '{bag_format}'; known: "
                                f"{', '.join(BAG_FORMATS)}")
        self.path = Path(path)
        if self.path.exists():
            raise BagWriteError(f'{self.path}: exists already, not overwriting')
        self.format = bag_format
        self.typestore = ros1_typestore() if bag_format == 'ros1' else ros2_typestore()
        self.build = MessageBuilder(self.typestore)
        self._writer: Ros1Writer | Ros2Writer
        if bag_format == 'ros1':
            self._writer = Ros1Writer(self.path)
        else:
            plugin = StoragePlugin.MCAP if bag_format == 'mcap' else StoragePlugin.SQLITE3
            self._writer = Ros2Writer(self.path, version=Ros2Writer.VERSION_LATEST,
                                      storage_plugin=plugin)
        self._connections: dict[str, Connection] = {}

    def __enter__(self) -> BagWriter:
        """Create the bag."""
        self._writer.open()
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        """Finish the bag: write its index and metadata."""
        self._writer.close()

    def write(self, topic: str, timestamp_ns: int, message: Any) -> None:
        """Append ``message`` (an instance of `typestore`'s classes) at bag time ``timestamp_ns``.

        A topic's type is fixed by its first message.
        """
        msgtype = message.__msgtype__
        connection = self._connections.get(topic)
        if connection is None:
            connection = self._writer.add_connection(topic, msgtype, typestore=self.typestore)
            self._connections[topic] = connection
        elif connection.msgtype != msgtype:
            raise BagWriteError(f'{self.path}: topic {topic} holds {connection.msgtype}, '
                                f'not {msgtype}')
        if self.format == 'ros1':
            data = self.typestore.serialize_ros1(message, msgtype)
        else:
            data = self.typestore.serialize_cdr(message, msgtype)
        self._writer.write(connection, timestamp_ns, data)
