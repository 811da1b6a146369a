"""ROS 2 bags (MCAP storage) through rosbags: written from several threads as the
samples come, and read back by topic.

A bag is a directory (``metadata.yaml`` and ``<name>_0.mcap``), as ``ros2 bag`` makes
one. rosbags writes the MCAP file in chunks of about 1 MiB as they fill; the summary and
``metadata.yaml`` at :meth:`BagWriter.close`.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from headd.drivers.errors import HeadError
from headd.ros2.messages import STRING, typestore


class BagError(HeadError):
    """A bag could not be written or read (the message says which and why): to a replay
    backend, what a lost device is to a driver."""


class BagWriter:
    """A bag at ``path`` (which must not exist), open until :meth:`close`."""

    def __init__(self, path: str | Path) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists: a bag is written to a new directory")
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except (OSError, WriterError) as err:
            reason = getattr(err, "strerror", None) or err
            raise BagError(f"cannot write a bag at {self.path}: {reason}") from None
        self._connections: dict[str, Any] = {}
        self._lock = threading.Lock()
        self.messages = 0
        self.bytes = 0
        self.counts: dict[str, int] = {}
        self._closed = False

    def write(self, topic: str, ros_type: str, time_ns: int, data: bytes) -> None:
        """One message (CDR) on ``topic`` of ``ros_type``, received at ``time_ns``."""
        with self._lock:
            if self._closed:
                return
            connection = self._connections.get(topic)
            if connection is None:
                connection = self._writer.add_connection(topic, ros_type, typestore=typestore())
                self._connections[topic] = connection
            self._writer.write(connection, time_ns, data)
            self.messages += 1
            self.bytes += len(data)
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def write_text(self, topic: str, time_ns: int, text: str) -> None:
        """A text (headd's JSON) as a ``std_msgs/msg/String``."""
        store = typestore()
        data = store.serialize_cdr(store.types[STRING](data=text), STRING)
        self.write(topic, STRING, time_ns, bytes(data))

    def remove_if_empty(self) -> None:
        """The bag closed and, with nothing in it, its directory gone (a recording that
        found nothing to record leaves no empty bag behind)."""
        self.close()
        if self.messages == 0:
            import shutil

            shutil.rmtree(self.path, ignore_errors=True)

    def close(self) -> None:
        """The last chunk, the summary and metadata.yaml; safe twice."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.close()


METADATA = "metadata.yaml"


def check_files(path: str | Path) -> None:
    """Refuse a bag whose files are not regular files, or whose metadata.yaml is larger
    than a config may be, before rosbags opens them: it would wait for ever on a FIFO,
    and parse a metadata.yaml of 200 MB for minutes. A missing file is rosbags's to say."""
    from headd.config.files import MAX_FILE_BYTES, open_regular_file, too_large

    bag = Path(path)
    for file in [bag / METADATA, *sorted(bag.glob("*.mcap"))]:
        try:
            with open_regular_file(file) as f:
                if file.name == METADATA and os.fstat(f.fileno()).st_size > MAX_FILE_BYTES:
                    raise too_large(MAX_FILE_BYTES)
        except FileNotFoundError:
            continue
        except OSError as err:
            raise BagError(f"cannot read the bag {path}: {file.name}: "
                           f"{err.strerror or err}") from None


def read_messages(path: str | Path, topics: Sequence[str] | None = None
                  ) -> Iterator[tuple[str, int, Any]]:
    """(topic, time [ns], decoded message) of the bag at ``path`` in time order, of
    ``topics`` (None: all; none of them in the bag: nothing)."""
    from rosbags.rosbag2 import Reader, ReaderError

    store = typestore()
    check_files(path)
    try:
        with Reader(Path(path)) as reader:
            connections = [c for c in reader.connections
                           if topics is None or c.topic in topics]
            if not connections:
                return        # rosbags reads an empty list of connections as all of them
            for connection, time_ns, data in reader.messages(connections=connections):
                yield connection.topic, time_ns, store.deserialize_cdr(data, connection.msgtype)
    except (OSError, ValueError, ReaderError) as err:
        raise BagError(f"cannot read the bag {path}: {err}") from None


def bag_topics(path: str | Path) -> dict[str, tuple[str, int]]:
    """Each topic of the bag at ``path``: its type and message count."""
    from rosbags.rosbag2 import Reader, ReaderError

    check_files(path)
    try:
        with Reader(Path(path)) as reader:
            return {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    except (OSError, ValueError, ReaderError) as err:
        raise BagError(f"cannot read the bag {path}: {err}") from None


def repair(path: str | Path) -> tuple[Path, int]:
    """A bag whose writer was killed made readable again: its MCAP file's whole chunks
    (all but the last, which was still being filled) written into a new bag at ``path``,
    the original moved aside to ``<path>.killed`` once the new one is whole. (The new
    bag, the messages in it.)"""
    import shutil

    from rosbags.typesys import TypesysError

    from headd.ros2.mcap_scan import messages

    path = Path(path)
    files = sorted(path.glob("*.mcap"))
    if len(files) != 1:
        raise BagError(f"{path}: expected one .mcap file in it, found {len(files)}")
    if (path / METADATA).exists():
        raise BagError(f"{path} was closed (it has its metadata.yaml): nothing to repair")
    check_files(path)
    aside = path.with_name(path.name + ".killed")
    work = path.with_name(path.name + ".repairing")
    for taken in (aside, work):
        if taken.exists():
            raise BagError(f"{taken} exists: move it away first")
    bag = BagWriter(work)
    try:
        for topic, ros_type, time_ns, data in messages(files[0]):
            bag.write(topic, ros_type, time_ns, data)
    except (ValueError, OSError, TypesysError) as err:   # a damaged record, an unknown type
        bag.close()
        shutil.rmtree(work, ignore_errors=True)
        raise BagError(f"{files[0]}: not a bag headd can repair: {err}") from None
    bag.close()
    if bag.messages == 0:
        shutil.rmtree(work, ignore_errors=True)
        raise BagError(f"{files[0]}: no whole chunk in it (killed within its first MiB): "
                       "nothing to recover")
    try:
        path.rename(aside)
        work.rename(path)
        # rosbags names the file after its directory, and metadata.yaml names the file.
        (path / f"{work.name}.mcap").rename(path / f"{path.name}.mcap")
        meta = path / "metadata.yaml"
        meta.write_text(meta.read_text().replace(f"{work.name}.mcap", f"{path.name}.mcap"))
    except OSError as err:
        raise BagError(f"repairing {path}: {err.strerror or err} (the recovered bag is at "
                       f"{work}, the original at {aside})") from None
    return path, bag.messages
