"""The records of an MCAP file read from its start, for a file that was never closed (its
writer killed): every whole chunk's messages, with their channels and schemas, where a
reader that needs the summary at the end finds nothing. The layout is MCAP's
(mcap.dev/spec): the magic, then records of an opcode (1 byte), a length (uint64) and
that many bytes, all integers little-endian."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
SCHEMA, CHANNEL, MESSAGE, CHUNK = 0x03, 0x04, 0x05, 0x06


class _Reader:
    def __init__(self, data: bytes | memoryview, pos: int = 0) -> None:
        self.data, self.pos = data, pos

    def take(self, fmt: str) -> int:
        (value,) = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += struct.calcsize(fmt)
        return value

    def string(self) -> str:
        n = self.take("<I")
        self.pos += n
        return bytes(self.data[self.pos - n:self.pos]).decode()

    def block(self, fmt: str) -> memoryview:
        n = self.take(fmt)
        self.pos += n
        return memoryview(self.data)[self.pos - n:self.pos]


def _records(data: bytes | memoryview, pos: int) -> Iterator[tuple[int, memoryview]]:
    """(opcode, content) of each whole record from ``pos``; a cut one ends it."""
    view = memoryview(data)
    while pos + 9 <= len(view):
        op, length = struct.unpack_from("<BQ", view, pos)
        end = pos + 9 + length
        if end > len(view):
            return
        yield op, view[pos + 9:end]
        pos = end


def messages(path: str | Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, type, log time [ns], data) of every message in the whole chunks of the
    MCAP file ``path`` (chunks compressed are not read: headd's bags have none)."""
    data = Path(path).read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError(f"{path} is not an MCAP file")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    for op, body in _records(data, len(MAGIC)):
        if op != CHUNK:
            continue
        r = _Reader(body)
        r.pos += 8 + 8 + 8 + 4                 # start, end, uncompressed size and CRC
        if r.string():                          # a compression: not written by headd
            continue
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
                topic, schema_id = channels[channel_id]
                yield topic, schemas[schema_id], log_time, bytes(record[rr.pos:])
