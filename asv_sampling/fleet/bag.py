"""rosbag2 writer for a mission's topics (the ``rosbags`` package: bags ``ros2 bag`` and Foxglove read).

Why raw CDR: the recorder subscribes with ``raw=True`` and stores the serialized bytes exactly as DDS delivered them,
so there is no per-message (de)serialisation cost and the bag holds what the nodes really sent. Message
definitions come from the ROS 2 Jazzy type store, with the standard type names (``geometry_msgs/msg/PoseStamped``).
"""

from __future__ import annotations

from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
DEFAULT_STORAGE = "mcap"  # Jazzy's default, and what Foxglove opens directly; sqlite3 stays an option


class BagError(RuntimeError):
    """The bag cannot be written (path exists, unknown type, storage)."""


class BagWriter:
    """Append-only rosbag2 writer keyed by topic; open with :meth:`open`, always :meth:`close`."""

    def __init__(self, path: str | Path, storage: str = DEFAULT_STORAGE) -> None:
        if storage not in STORAGES:
            raise BagError(f"bag storage must be one of {sorted(STORAGES)}, got {storage!r}")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: bag folder already exists; choose a new --out directory")
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(self.path, version=8, storage_plugin=STORAGES[storage])
        self._conns: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self._open = False

    def open(self) -> BagWriter:
        self._writer.open()
        self._open = True
        return self

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare a topic (``pkg/msg/Type``) before writing to it; re-adding is a no-op."""
        if topic in self._conns:
            return
        if msgtype not in self._typestore.types:
            raise BagError(f"{topic}: message type {msgtype!r} is not in the ROS 2 Jazzy type store")
        self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=self._typestore)
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Store one serialized (CDR) message received at ``timestamp_ns``."""
        if not self._open:
            return
        self._writer.write(self._conns[topic], int(timestamp_ns), data)
        self.counts[topic] += 1

    def close(self) -> None:
        if self._open:
            self._open = False
            self._writer.close()


def bag_message_counts(path: str | Path) -> dict[str, int] | None:
    """Messages per topic of a closed bag (its metadata), None for one that cannot be read: a bag whose writer was
    killed has no metadata yet (``ros2 bag reindex`` rebuilds it)."""
    from rosbags.rosbag2 import Reader, ReaderError

    try:
        with Reader(Path(path)) as reader:
            return {topic: int(info.msgcount) for topic, info in sorted(reader.topics.items())}
    except (ReaderError, OSError, ValueError):
        return None


def read_bag(path: str | Path) -> dict[str, list[tuple[int, object]]]:
    """Every message of a bag, deserialized, by topic: for tests and quick inspection."""
    from rosbags.rosbag2 import Reader

    typestore = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list[tuple[int, object]]] = {}
    with Reader(Path(path)) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, typestore.deserialize_cdr(raw, conn.msgtype)))
    return out
