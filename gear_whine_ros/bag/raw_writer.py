"""Writing serialized messages of any topics as they come, in the rig bags' format.

Each message is appended as its CDR bytes (no deserialising, which would cost more than
the write); records are buffered and handed to the MCAP storage in blocks, the way the
offline runner's `RigBagWriter` does, so the per-message cost is one struct pack. The
bag is the same format as the offline runner's: rosbag2 directory, zstd-chunked MCAP,
`metadata.yaml`, the topics' connections and QoS profiles. The recorder node writes the
rig's ticks with `RigBagWriter` (from its record blocks); this writer takes topics
message by message, e.g. a bag cut from another one or of another layout.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from types import TracebackType

import numpy as np

from gear_whine_ros.bag.mcap_reader import MESSAGE_HEADER
from gear_whine_ros.bag.mcap_storage import BagStorage
from gear_whine_ros.contract.topics import TopicSpec

FLUSH_MESSAGES = 4096  # records buffered before they go to the MCAP chunk


class RawBagWriter:
    """A new rosbag2 directory for the given topics; `write` takes serialized messages.

    Use as a context manager (or call `close`): the bag is finalised (index, summary,
    metadata.yaml) also when the block ends with an exception.
    """

    def __init__(self, path: str | Path, topics: tuple[TopicSpec, ...]) -> None:
        self.path = Path(path)
        self._storage = BagStorage(self.path)
        self._ids = {spec.name: self._storage.add_topic(spec) for spec in topics}
        self._sequence: dict[int, int] = dict.fromkeys(self._ids.values(), 0)
        self._pending: list[bytes] = []
        self._index: dict[int, tuple[list[int], list[int]]] = defaultdict(lambda: ([], []))
        self._size = 0
        self._closed = False
        self.counts: dict[str, int] = dict.fromkeys(self._ids, 0)

    def write(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Append one serialized message of `topic` logged at `log_time_ns`."""
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")
        cid = self._ids[topic]
        self._sequence[cid] += 1  # MCAP sequence: per channel from 1, so gaps would show
        header = MESSAGE_HEADER.pack(0x05, MESSAGE_HEADER.size - 9 + len(data), cid,
                                      self._sequence[cid] % 2**32, log_time_ns, log_time_ns)
        times, offsets = self._index[cid]
        times.append(log_time_ns)
        offsets.append(self._size)
        self._pending += (header, data)
        self._size += len(header) + len(data)
        self.counts[topic] += 1
        if len(self._pending) >= 2 * FLUSH_MESSAGES:
            self.flush()

    def flush(self) -> None:
        """Hand the buffered records to the MCAP storage (a chunk is written when full)."""
        if not self._pending:
            return
        index = [(cid, np.asarray(t, dtype=np.uint64), np.asarray(o, dtype=np.uint64))
                 for cid, (t, o) in self._index.items()]
        self._storage.write_block(b"".join(self._pending), index)
        self._pending, self._size = [], 0
        self._index.clear()

    def close_chunk(self) -> None:
        """Write what is buffered to disk as a complete chunk now (the recorder's timer).

        A killed writer loses at most what came after the last closed chunk.
        """
        self.flush()
        self._storage.close_chunk()

    def abort(self) -> None:
        """After a write error (disk full): close the file as it is, without a summary.

        The closed chunks on disk stay readable by `gear-whine bag repair`.
        """
        if self._closed:
            return
        self._closed = True
        self._storage.abort()

    def close(self) -> None:
        """Finalise the bag; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self.flush()
        finally:
            self._storage.close()

    def __enter__(self) -> RawBagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
