"""The records of an MCAP file read from its start, for a file that was never closed (its
writer killed): every whole chunk's messages, with their channels and schemas, where a
reader that needs the summary at the end finds nothing. The layout is MCAP's
(mcap.dev/spec): the magic, then records of an opcode (1 byte), a length (uint64) and
that many bytes, all integers little-endian."""

from __future__ import annotations

import mmap
import struct
from collections.abc import Iterator
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
SCHEMA, CHANNEL, MESSAGE, CHUNK = 0x03, 0x04, 0x05, 0x06


class _Reader:
    def __init__(self, data: bytes, pos: int = 0) -> None:
        self.data, self.pos = data, pos

    def take(self, fmt: str) -> int:
        try:
            (value,) = struct.unpack_from(fmt, self.data, self.pos)
        except struct.error:
            raise ValueError(f"a record of {len(self.data)} bytes ends inside one of its "
                             "fields (a damaged file?)") from None
        self.pos += struct.calcsize(fmt)
        return value

    def _bytes(self, n: int) -> bytes:
        if self.pos + n > len(self.data):
            raise ValueError(f"a field of {n} bytes runs past the end of its record of "
                             f"{len(self.data)} bytes (a damaged file?)")
        self.pos += n
        return bytes(self.data[self.pos - n:self.pos])

    def string(self) -> str:
        raw = self._bytes(self.take("<I"))
        try:
            return raw.decode()
        except UnicodeDecodeError:
            raise ValueError(f"a name that is not UTF-8 text ({raw[:40]!r}; a damaged "
                             "file?)") from None

    def block(self, fmt: str) -> bytes:
        return self._bytes(self.take(fmt))


def _records(data: bytes | mmap.mmap, pos: int) -> Iterator[tuple[int, bytes]]:
    """(opcode, content, a copy) of each whole record from ``pos``; a cut one ends it."""
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        end = pos + 9 + length
        if end > len(data):
            return
        yield op, data[pos + 9:end]
        pos = end


def messages(path: str | Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, type, log time [ns], data) of every message in the whole chunks of the
    MCAP file ``path`` (mapped, not read into memory). A compressed chunk is refused:
    headd's bags have none; so is anything that is not a regular file (an OSError), and
    a damaged record, as a ValueError saying what is wrong with it."""
    from headd.config.files import open_regular_file

    with open_regular_file(path) as file:
        if not file.read(len(MAGIC)) == MAGIC:
            raise ValueError(f"{path} is not an MCAP file")
        with mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ) as data:
            yield from _messages(data)


def _messages(data: mmap.mmap) -> Iterator[tuple[str, str, int, bytes]]:
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    for op, body in _records(data, len(MAGIC)):
        if op != CHUNK:
            continue
        r = _Reader(body)
        r.pos += 8 + 8 + 8 + 4                 # start, end, uncompressed size and CRC
        compression = r.string()
        if compression:
            raise ValueError(f"a chunk compressed with {compression} (headd writes none)")
        inner = r.block("<Q")
        for kind, record in _records(inner, 0):
            rr = _Reader(record)
            if kind == SCHEMA:
                schema_id = rr.take("<H")
                schemas[schema_id] = rr.string()
            elif kind == CHANNEL:
                channel_id, schema_id = rr.take("<H"), rr.take("<H")
                channels[channel_id] = (rr.string(), schema_id)
            elif kind == MESSAGE:
                channel_id = rr.take("<H")
                rr.pos += 4                     # sequence
                log_time = rr.take("<Q")
                rr.pos += 8                     # publish time
                if channel_id not in channels:
                    raise ValueError(f"a message on channel {channel_id}, which no channel "
                                     "record before it declares (a damaged file?)")
                topic, schema_id = channels[channel_id]
                if schema_id not in schemas:
                    raise ValueError(f"channel {topic!r} has schema {schema_id}, which no "
                                     "schema record before it declares (a damaged file?)")
                yield topic, schemas[schema_id], log_time, bytes(record[rr.pos:])
