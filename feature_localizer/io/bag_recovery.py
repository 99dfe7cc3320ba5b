"""Read a damaged bag record by record, up to the first damage, and say where that is.

`rosbags` reads bags through their index (MCAP summary, ROS 1 index records, sqlite3's
B-trees), so a truncated or corrupted file fails as a whole. These scanners walk the storage
file from its start instead, following the published record layouts (MCAP specification,
ROS bag format 2.0, rosbag2's sqlite3 schema), yield every message before the damage, and then
raise `BagDamagedError` with the byte offset (or sqlite3 row) where reading stopped.
"""

from __future__ import annotations

import bz2
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
import sqlite3
import struct
import tempfile
from typing import BinaryIO
import zlib

from backports import zstd
from lz4.frame import decompress as lz4_decompress  # type: ignore[import-untyped]

from feature_localizer.errors import FeatureLocalizerError

MCAP_MAGIC = b'\x89MCAP0\r\n'
ROS1_MAGIC = b'#ROSBAG V2.0\n'


class BagDamagedError(FeatureLocalizerError):
    """A bag is damaged: names the file, where reading stopped, and what broke."""

    def __init__(self, path: Path, where: str, reason: str) -> None:
        self.path, self.where, self.reason = path, where, reason
        super().__init__(f'{path}: {where}: {reason}')


@dataclass(frozen=True)
class RawMessage:
    """One serialized message as stored, with its type and the type's definition text."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes
    #: ``.msg``-format definition (with dependencies) if the bag stores one, else ''.
    definition: str


def scan(path: Path) -> Iterator[RawMessage]:
    """Yield the messages of a storage file (``.mcap``, ``.db3`` or ROS 1 ``.bag``) in order.

    Raises
    ------
    BagDamagedError
        After the last readable message, if the file is damaged or cut short.

    """
    scanners: dict[str, Callable[[Path], Iterator[RawMessage]]] = {
        '.mcap': scan_mcap, '.db3': scan_sqlite3, '.bag': scan_ros1}
    scanner = scanners.get(path.suffix)
    if scanner is None:
        raise BagDamagedError(path, 'file name', f"unknown storage suffix '{path.suffix}'; known: "
                         f"{', '.join(scanners)}")
    return scanner(path)


# --- MCAP -------------------------------------------------------------------------------------

class _DamageError(Exception):
    """Raised inside a scanner: ``offset`` is where the broken record starts."""

    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(reason)
        self.offset, self.reason = offset, reason


class _Fields:
    """Little-endian fields read one after another from a record body."""

    def __init__(self, body: bytes) -> None:
        self.body, self.at = body, 0

    def take(self, size: int) -> bytes:
        if self.at + size > len(self.body):
            raise ValueError('record shorter than its fields')
        chunk = self.body[self.at:self.at + size]
        self.at += size
        return chunk

    def uint(self, fmt: str) -> int:
        value: int = struct.unpack('<' + fmt, self.take(struct.calcsize(fmt)))[0]
        return value

    def string(self) -> str:
        return self.take(self.uint('I')).decode()

    def rest(self) -> bytes:
        return self.body[self.at:]


def scan_mcap(path: Path) -> Iterator[RawMessage]:
    """Yield the messages of an MCAP file (chunked or not; chunks plain, lz4 or zstd)."""
    schemas: dict[int, tuple[str, str]] = {}
    channels: dict[int, tuple[str, int]] = {}
    with path.open('rb') as stream:
        if stream.read(8) != MCAP_MAGIC:
            raise BagDamagedError(path, 'byte 0', 'not an MCAP file (no magic)')
        try:
            for offset, opcode, body, cut in _mcap_records(stream):
                if opcode == 0x02:  # footer: the file is whole
                    return
                yield from _mcap_record(opcode, body, offset, cut, schemas, channels)
        except _DamageError as damage:
            raise BagDamagedError(path, f'byte {damage.offset}', damage.reason) from None
    raise BagDamagedError(path, f'byte {path.stat().st_size}', 'file ends without an MCAP footer '
                     '(cut short)')


def _mcap_records(stream: BinaryIO, chunk_offset: int | None = None,
                  ) -> Iterator[tuple[int, int, bytes, bool]]:
    """Yield ``(offset, opcode, body, cut)``; records inside a chunk report the chunk's offset.

    A record cut short is yielded with ``cut`` set (its readable part may hold messages), and
    then `_DamageError` is raised.
    """
    while True:
        offset = stream.tell() if chunk_offset is None else chunk_offset
        opcode = stream.read(1)
        if not opcode:
            return
        length = stream.read(8)
        if len(length) < 8:
            raise _DamageError(offset, 'record cut short in its length field')
        (size,) = struct.unpack('<Q', length)
        body = stream.read(size)
        if len(body) < size:
            yield offset, opcode[0], body, True
            raise _DamageError(offset, f'record of {size} bytes cut short after {len(body)}')
        yield offset, opcode[0], body, False


def _mcap_record(opcode: int, body: bytes, offset: int, cut: bool,
                 schemas: dict[int, tuple[str, str]],
                 channels: dict[int, tuple[str, int]]) -> Iterator[RawMessage]:
    """Yield the messages of one record; of a cut record, those of an uncompressed chunk."""
    fields = _Fields(body)
    if cut and opcode != 0x06:
        return
    try:
        if opcode == 0x03:  # schema
            schema_id = fields.uint('H')
            name, _encoding = fields.string(), fields.string()
            schemas[schema_id] = (name, fields.take(fields.uint('I')).decode())
        elif opcode == 0x04:  # channel
            channel_id, schema_id = fields.uint('H'), fields.uint('H')
            channels[channel_id] = (fields.string(), schema_id)
        elif opcode == 0x05:  # message
            channel_id = fields.uint('H')
            fields.uint('I')  # sequence
            log_time = fields.uint('Q')
            fields.uint('Q')  # publish time
            topic, schema_id = channels[channel_id]
            msgtype, definition = schemas.get(schema_id, ('', ''))
            yield RawMessage(topic, msgtype, log_time, fields.rest(), definition)
        elif opcode == 0x06:  # chunk
            for _ in range(2):
                fields.uint('Q')  # message start and end time
            uncompressed_size, crc = fields.uint('Q'), fields.uint('I')
            compression = fields.string()
            if cut:
                if compression == '':
                    fields.uint('Q')  # records length
                    yield from _salvaged_mcap_chunk(fields.rest(), offset, schemas, channels)
                return
            records = _decompress(fields.take(fields.uint('Q')), compression, uncompressed_size)
            if crc and zlib.crc32(records) != crc:
                raise ValueError('chunk CRC mismatch')
            for _, inner_opcode, inner, inner_cut in _mcap_records(BytesIO(records), offset):
                yield from _mcap_record(inner_opcode, inner, offset, inner_cut, schemas,
                                        channels)
    except _DamageError:
        raise
    except (ValueError, KeyError, UnicodeDecodeError, zstd.ZstdError, RuntimeError) as err:
        raise _DamageError(offset, f'broken record (opcode 0x{opcode:02x}): {err}') from None


def _salvaged_mcap_chunk(records: bytes, offset: int, schemas: dict[int, tuple[str, str]],
                         channels: dict[int, tuple[str, int]]) -> Iterator[RawMessage]:
    """Yield the messages of the whole records at the start of a cut, uncompressed chunk."""
    try:
        for _, opcode, body, cut in _mcap_records(BytesIO(records), offset):
            yield from _mcap_record(opcode, body, offset, cut, schemas, channels)
    except _DamageError:
        return


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        return zstd.decompress(data)
    if compression == 'lz4':
        out: bytes = lz4_decompress(data)
        return out
    if compression == 'bz2':
        return bz2.decompress(data)
    raise ValueError(f"unknown compression '{compression}'")


# --- ROS 1 ------------------------------------------------------------------------------------

def scan_ros1(path: Path) -> Iterator[RawMessage]:
    """Yield the messages of a ROS 1 bag (format 2.0; chunks none, bz2 or lz4)."""
    connections: dict[int, tuple[str, str, str]] = {}
    index_pos = 0
    with path.open('rb') as stream:
        if stream.read(len(ROS1_MAGIC)) != ROS1_MAGIC:
            raise BagDamagedError(path, 'byte 0', 'not a ROS 1 bag of format 2.0 (no magic)')
        try:
            for offset, header, data, cut in _ros1_records(stream):
                if header.get('op') == b'\x03':  # bag header
                    index_pos = struct.unpack('<Q', header['index_pos'])[0]
                elif header.get('op') == b'\x05':  # chunk
                    yield from _ros1_chunk(header, data, offset, cut, connections)
                elif not cut:
                    yield from _ros1_record(header, data, connections)
        except _DamageError as damage:
            raise BagDamagedError(path, f'byte {damage.offset}', damage.reason) from None
        except (KeyError, ValueError, struct.error, OSError) as err:
            raise BagDamagedError(path, f'byte {stream.tell()}', f'broken record: {err}') from None
    end = path.stat().st_size
    if index_pos == 0 or index_pos > end:
        raise BagDamagedError(path, f'byte {end}', f'file ends before its index (index_pos '
                         f'{index_pos}): cut short or never closed')


def _ros1_chunk(header: dict[str, bytes], data: bytes, offset: int, cut: bool,
                connections: dict[int, tuple[str, str, str]]) -> Iterator[RawMessage]:
    """Yield the messages of a chunk; of a cut one, those of its whole records if uncompressed."""
    compression = header['compression'].decode()
    if cut and compression != 'none':
        return
    records = data if compression == 'none' else _decompress(
        data, compression, struct.unpack('<I', header['size'])[0])
    try:
        for _, inner_header, inner_data, inner_cut in _ros1_records(BytesIO(records), offset):
            if not inner_cut:
                yield from _ros1_record(inner_header, inner_data, connections)
    except _DamageError:
        if not cut:
            raise


def _ros1_records(stream: BinaryIO, chunk_offset: int | None = None,
                  ) -> Iterator[tuple[int, dict[str, bytes], bytes, bool]]:
    """Yield ``(offset, header, data, cut)`` like `_mcap_records`."""
    while True:
        offset = stream.tell() if chunk_offset is None else chunk_offset
        length = stream.read(4)
        if not length:
            return
        try:
            header = _ros1_header(_read_sized(stream, length))
            size_field = stream.read(4)
            if len(size_field) < 4:
                raise ValueError('record cut short in its data length field')
        except ValueError as err:
            raise _DamageError(offset, str(err)) from None
        (size,) = struct.unpack('<I', size_field)
        data = stream.read(size)
        if len(data) < size:
            yield offset, header, data, True
            raise _DamageError(offset, f'record data of {size} bytes cut short after {len(data)}')
        yield offset, header, data, False


def _read_sized(stream: BinaryIO, length: bytes) -> bytes:
    if len(length) < 4:
        raise ValueError('record cut short in a length field')
    (size,) = struct.unpack('<I', length)
    body = stream.read(size)
    if len(body) < size:
        raise ValueError(f'record header of {size} bytes cut short after {len(body)}')
    return body


def _ros1_header(raw: bytes) -> dict[str, bytes]:
    fields: dict[str, bytes] = {}
    at = 0
    while at < len(raw):
        if at + 4 > len(raw):
            raise ValueError('header field cut short')
        (size,) = struct.unpack_from('<I', raw, at)
        name, sep, value = raw[at + 4:at + 4 + size].partition(b'=')
        if not sep:
            raise ValueError('header field without "="')
        fields[name.decode()] = value
        at += 4 + size
    return fields


def _ros1_record(header: dict[str, bytes], data: bytes,
                 connections: dict[int, tuple[str, str, str]]) -> Iterator[RawMessage]:
    op = header.get('op', b'\x00')[0]
    if op == 0x07:  # connection
        fields = _ros1_header(data)
        connections[struct.unpack('<I', header['conn'])[0]] = (
            header['topic'].decode(), fields['type'].decode(),
            fields.get('message_definition', b'').decode())
    elif op == 0x02:  # message data
        topic, msgtype, definition = connections[struct.unpack('<I', header['conn'])[0]]
        sec, nsec = struct.unpack('<II', header['time'])
        yield RawMessage(topic, _ros2_name(msgtype), sec * 1_000_000_000 + nsec, data,
                         definition)


def _ros2_name(msgtype: str) -> str:
    """``pkg/Type`` → ``pkg/msg/Type``, the names type stores use."""
    package, _, name = msgtype.partition('/')
    return msgtype if '/msg/' in msgtype else f'{package}/msg/{name}'


# --- sqlite3 ----------------------------------------------------------------------------------

def scan_sqlite3(path: Path) -> Iterator[RawMessage]:
    """Yield the rows of a rosbag2 sqlite3 file in insertion order until one fails to read.

    A file cut short is read from a copy of its whole pages whose header says so (SQLite
    refuses a file shorter than its header's page count).
    """
    with tempfile.TemporaryDirectory() as scratch:
        readable, cut_at = _whole_pages(path, Path(scratch) / path.name)
        yield from _sqlite3_rows(path, readable, cut_at)


def _whole_pages(path: Path, copy: Path) -> tuple[Path, int | None]:
    """Return the file to read and, if ``path`` is cut short, its size."""
    with path.open('rb') as stream:
        header = stream.read(100)
    if len(header) < 100 or not header.startswith(b'SQLite format 3\x00'):
        raise BagDamagedError(path, 'byte 0', 'not an SQLite 3 database (no header)')
    page_size = struct.unpack('>H', header[16:18])[0]
    page_size = 65536 if page_size == 1 else page_size
    pages = struct.unpack('>I', header[28:32])[0]
    size = path.stat().st_size
    if size >= pages * page_size:
        return path, None
    whole = bytearray(path.read_bytes()[:size // page_size * page_size])
    whole[28:32] = struct.pack('>I', size // page_size)
    copy.write_bytes(bytes(whole))
    return copy, size


def _sqlite3_rows(path: Path, readable: Path, cut_at: int | None) -> Iterator[RawMessage]:
    last_id = 0
    try:
        database = sqlite3.connect(f'file:{readable}?mode=ro', uri=True)
    except sqlite3.Error as err:
        raise BagDamagedError(path, 'open', str(err)) from None
    try:
        topics = {row[0]: (row[1], row[2]) for row in
                  database.execute('SELECT id, name, type FROM topics')}
        definitions = _sqlite3_definitions(database)
        for row_id, topic_id, timestamp, data in database.execute(
                'SELECT id, topic_id, timestamp, data FROM messages ORDER BY id'):
            last_id = row_id
            topic, msgtype = topics[topic_id]
            yield RawMessage(topic, msgtype, timestamp, bytes(data),
                             definitions.get(msgtype, ''))
    except (sqlite3.Error, KeyError) as err:
        where = f'after message row {last_id}'
        if cut_at is not None:
            where = f'byte {cut_at} (file cut short), {where}'
        raise BagDamagedError(path, where, f'database: {err}') from None
    finally:
        database.close()
    if cut_at is not None:
        raise BagDamagedError(path, f'byte {cut_at}',
                              f'file cut short after message row {last_id}')


def _sqlite3_definitions(database: sqlite3.Connection) -> dict[str, str]:
    tables = {row[0] for row in database.execute("SELECT name FROM sqlite_master "
                                                 "WHERE type = 'table'")}
    if 'message_definitions' not in tables:
        return {}
    return {row[0]: row[2] for row in database.execute(
        'SELECT topic_type, encoding, encoded_message_definition FROM message_definitions')
        if row[1] == 'ros2msg'}
