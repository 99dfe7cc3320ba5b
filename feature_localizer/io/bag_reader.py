"""Read bags: ROS 1 ``.bag``, ROS 2 directories (sqlite3 or MCAP), bare ``.mcap`` / ``.db3`` files.

::

    with BagReader(path) as bag:
        for item in bag.messages(['/cam0/image_raw']):
            frame = to_opencv(item.message)

An intact bag is read through its index with `rosbags`' ``AnyReader``, types from the
definitions the bag stores. A bag that cannot be read that way (cut short, overwritten) is
scanned record by record (`bag_recovery`): every message before the damage is yielded, and
then `BagDamagedError` names the file and the byte offset. ``messages(strict=False)`` stops at
the damage instead and leaves it in `BagReader.damage`.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from dataclasses import dataclass
import os
from pathlib import Path
import sqlite3
import struct
from types import TracebackType
from typing import Any

import apsw
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import get_types_from_msg, get_typestore, Stores, TypesysError
from rosbags.typesys.store import Typestore

from feature_localizer.errors import FeatureLocalizerError
from feature_localizer.io.bag_recovery import BagDamagedError, RawMessage, scan
from feature_localizer.io.ros1_conversion import Ros1ToRos2
from feature_localizer.io.typestores import ros1_typestore, ros2_typestore

#: What a damaged bag makes `rosbags` (or the file system under it) raise; rosbags reads
#: sqlite3 bags with apsw, whose errors (``apsw.CorruptError``, ...) are not sqlite3's.
READ_ERRORS = (AnyReaderError, Ros1ReaderError, Ros2ReaderError, SerdeError, TypesysError,
               OSError, ValueError, KeyError, IndexError, struct.error, sqlite3.Error,
               apsw.Error, AssertionError)


#: Message types of camera frames.
IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')


class BagNotFoundError(FeatureLocalizerError):
    """The path is no bag the io layer can read."""


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    msgtype: str
    count: int


@dataclass(frozen=True)
class BagMessage:
    """One message: topic, type (``pkg/msg/Type``), bag time in ns, the deserialized message."""

    topic: str
    msgtype: str
    timestamp_ns: int
    message: Any


class BagReader:
    """A bag opened for reading (a context manager)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagNotFoundError(f'{self.path}: no such bag')
        self.is_ros1 = self.path.suffix == '.bag'
        self.storage = _storage_file(self.path)
        self.damage: BagDamagedError | None = None
        self._indexed: AnyReader | None = None
        self._topics: dict[str, TopicInfo] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None

    def __enter__(self) -> BagReader:
        """Open the bag through its index, or else scan it for what is readable."""
        default = ros1_typestore() if self.is_ros1 else ros2_typestore()
        try:
            reader = AnyReader([self.path], default_typestore=default)
            reader.open()
        except READ_ERRORS:
            self._topics = self._scan_topics()
            if not self._topics and self.damage is not None:
                raise self.damage from None  # nothing readable: no bag, or broken from the start
        else:
            self._indexed = reader
            self._topics = {name: TopicInfo(info.msgtype or '', info.msgcount)
                            for name, info in reader.topics.items()}
            if reader.message_count:
                self._start_ns, self._end_ns = reader.start_time, reader.end_time
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        """Close the bag."""
        if self._indexed is not None:
            self._indexed.close()

    @property
    def start_time_ns(self) -> int | None:
        """Bag time of the first message (None for an empty bag)."""
        return self._start_ns

    @property
    def end_time_ns(self) -> int | None:
        """Bag time of the last message (of the readable part, if damaged)."""
        return self._end_ns

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic name → type and message count (of the readable part, if damaged)."""
        return dict(self._topics)

    @property
    def image_topics(self) -> list[str]:
        """Topics of camera frames (`IMAGE_TYPES`), sorted."""
        return sorted(name for name, info in self._topics.items()
                      if info.msgtype in IMAGE_TYPES)

    def messages(self, topics: Collection[str] | None = None,
                 strict: bool = True) -> Iterator[BagMessage]:
        """Yield the messages of ``topics`` (all if None) in bag-time order.

        Raises
        ------
        BagDamagedError
            After the last readable message of a damaged bag, when ``strict``.

        """
        for item, _ in self._stored(topics, strict, decode=True):
            yield item

    def serialized_messages(self, topics: Collection[str] | None = None,
                            strict: bool = True) -> Iterator[tuple[BagMessage, bytes]]:
        """Yield each message with its ROS 2 CDR serialization, as DDS would carry it.

        A ROS 2 bag's data is its storage's, byte for byte, and is not decoded (the
        `BagMessage.message` is None); a ROS 1 message is decoded and converted to its ROS 2
        type (`Ros1ToRos2`).
        """
        if not self.is_ros1:
            for item, stored in self._stored(topics, strict, decode=False):
                yield item, bytes(stored)  # no copy when the storage gave bytes already
            return
        converter = Ros1ToRos2(ros2_typestore())
        for item, _ in self._stored(topics, strict, decode=True):
            yield item, converter.cdr(item.message, item.msgtype)

    def _stored(self, topics: Collection[str] | None, strict: bool,
                decode: bool) -> Iterator[tuple[BagMessage, bytes | memoryview]]:
        """Yield each message (None unless ``decode``) with the bytes the bag stores."""
        try:
            if self._indexed is not None:
                yield from self._indexed_messages(self._indexed, topics, decode)
            else:
                yield from self._scanned_messages(topics, decode)
        except BagDamagedError as damage:
            self.damage = damage
            if strict:
                raise

    def _indexed_messages(self, reader: AnyReader, topics: Collection[str] | None,
                          decode: bool) -> Iterator[tuple[BagMessage, bytes | memoryview]]:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        if not connections:
            return
        try:
            for connection, timestamp, data in reader.messages(connections):
                message = reader.deserialize(data, connection.msgtype) if decode else None
                yield (BagMessage(connection.topic, connection.msgtype, timestamp, message),
                       data)
        except READ_ERRORS as err:
            raise self._locate_damage(str(err)) from None

    def _scanned_messages(self, topics: Collection[str] | None,
                          decode: bool) -> Iterator[tuple[BagMessage, bytes | memoryview]]:
        decoder = _Decoder(self.is_ros1)
        for raw in scan(self.storage):
            if topics is None or raw.topic in topics:
                try:
                    message = decoder.decode(raw) if decode else None
                except READ_ERRORS as err:
                    raise BagDamagedError(self.storage, f'message at {raw.timestamp_ns} ns on '
                                          f'{raw.topic}', f'does not deserialize: {err}'
                                          ) from None
                yield BagMessage(raw.topic, raw.msgtype, raw.timestamp_ns, message), raw.data

    def _scan_topics(self) -> dict[str, TopicInfo]:
        counts: dict[str, TopicInfo] = {}
        try:
            for raw in scan(self.storage):
                seen = counts.get(raw.topic)
                counts[raw.topic] = TopicInfo(raw.msgtype, 1 + (seen.count if seen else 0))
                if self._start_ns is None or raw.timestamp_ns < self._start_ns:
                    self._start_ns = raw.timestamp_ns
                if self._end_ns is None or raw.timestamp_ns > self._end_ns:
                    self._end_ns = raw.timestamp_ns
        except BagDamagedError as damage:
            self.damage = damage
        return counts

    def _locate_damage(self, reason: str) -> BagDamagedError:
        """Return the scanner's account of where the bag breaks, else the index reader's."""
        try:
            for _ in scan(self.storage):
                pass
        except BagDamagedError as damage:
            return damage
        return BagDamagedError(self.storage, 'reading through the index', reason)


class _Decoder:
    """Deserialize scanned messages with the definitions the bag stores, else the defaults."""

    def __init__(self, is_ros1: bool) -> None:
        self.is_ros1 = is_ros1
        self.default = ros1_typestore() if is_ros1 else ros2_typestore()
        self.stored = get_typestore(Stores.EMPTY)

    def decode(self, raw: RawMessage) -> Any:
        store = self._store_for(raw)
        if self.is_ros1:
            return store.deserialize_ros1(raw.data, raw.msgtype)
        return store.deserialize_cdr(raw.data, raw.msgtype)

    def _store_for(self, raw: RawMessage) -> Typestore:
        if raw.msgtype in self.stored.types:
            return self.stored
        if raw.definition:
            self.stored.register(get_types_from_msg(raw.definition, raw.msgtype))
            return self.stored
        return self.default


def _storage_file(path: Path) -> Path:
    """Return the storage file of a bag: the path itself, or the one in a bag directory."""
    if not path.is_dir():
        return path
    files = sorted(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))
    if len(files) != 1:
        raise BagNotFoundError(f'{path}: a ROS 2 bag directory holds one .mcap or .db3 file, '
                          f'found {len(files)}')
    return files[0]
