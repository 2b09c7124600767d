"""Writing rig ticks to a bag: `RigBagWriter` lays out a batch of ticks as MCAP
records from the topics' CDR templates (bag.cdr_template) and hands them to the
storage (bag.mcap_storage) a chunk at a time."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import cast

import numpy as np

from gear_whine_ros.bag.cdr_template import TYPESTORE, CdrTemplate, fill_fields, topic_template
from gear_whine_ros.bag.mcap_reader import MESSAGE_HEADER
from gear_whine_ros.bag.mcap_storage import (
    CHUNK_BYTES,
    BagStorage,
    record_dtype,
    record_template,
)
from gear_whine_ros.bag.tick_batch import TickBatch, tick_values
from gear_whine_ros.contract import run_config
from gear_whine_ros.contract.topics import (
    FXLMS_WEIGHTS,
    MESH_FIELDS,
    TICK_TOPICS,
    TopicSpec,
)


@dataclass(frozen=True)
class _Channel:
    spec: TopicSpec
    channel: int  # the storage's channel id
    template: CdrTemplate
    base: int  # byte offset of this topic's record within a tick row (tick topics)
    record: bytes  # MCAP record template: header + CDR


class RigBagWriter:
    """Write rig ticks to a new rosbag2 directory (metadata.yaml + one zstd-chunked .mcap).

    Parameters
    ----------
    path : str | Path
        Bag directory to create; it must not exist, its parent must.
    mesh_fields : Sequence[str]
        Column names of `TickBatch.mesh` (label of /rig/mesh).
    weight_fields : Sequence[str] | None
        Column names of `TickBatch.weights`; None: no /fxlms/weights topic (until
        `set_weight_fields`).
    extra_topics : Sequence[TopicSpec]
        Topics written as serialized messages (`write_raw`), e.g. the graph's timing.

    Use as a context manager: the bag is closed and finalised (index, summary,
    metadata.yaml) when the block ends, also when it ends with an exception, so
    what was written is kept.
    """

    def __init__(
        self,
        path: str | Path,
        mesh_fields: Sequence[str] = MESH_FIELDS,
        weight_fields: Sequence[str] | None = None,
        extra_topics: Sequence[TopicSpec] = (),
    ) -> None:
        self.path = Path(path)
        self.mesh_fields = tuple(mesh_fields)
        self.weight_fields: tuple[str, ...] | None = None
        self._storage = BagStorage(self.path)
        self._channels: dict[str, _Channel] = {}
        base = 0
        for spec in TICK_TOPICS:
            channel = self._add_channel(spec, topic_template(spec, self.mesh_fields), base)
            base += len(channel.record)
        self._tick_channels = [self._channels[s.name] for s in TICK_TOPICS]
        if weight_fields is not None:
            self.set_weight_fields(weight_fields)
        self._extra: dict[str, int] = {}
        for spec in extra_topics:
            self._extra[spec.name] = self._storage.add_topic(spec)
        records = b"".join(c.record for c in self._tick_channels)
        self._tick_template = np.frombuffer(records, np.uint8)
        self._tick_dtypes = [
            record_dtype(c.template, c.base, len(records)) for c in self._tick_channels
        ]
        self._buffer = np.empty((0, len(records)), dtype=np.uint8)
        self._sequence: dict[str, int] = dict.fromkeys((*self._channels, *self._extra), 0)
        self._last_time = 0
        self._closed = False

    def _add_channel(self, spec: TopicSpec, template: CdrTemplate, base: int = 0) -> _Channel:
        cid = self._storage.add_topic(spec)
        channel = _Channel(spec, cid, template, base, record_template(cid, template))
        self._channels[spec.name] = channel
        return channel

    def set_weight_fields(self, fields: Sequence[str]) -> None:
        """Add /fxlms/weights with these column names (also after ticks were written: a
        recorder learns them from the first weights message)."""
        fields = tuple(fields)
        if self.weight_fields is not None:
            if fields != self.weight_fields:
                raise ValueError(f"weight fields {fields} differ from the bag's "
                                 f"{self.weight_fields}")
            return
        self.weight_fields = fields
        self._add_channel(FXLMS_WEIGHTS, topic_template(FXLMS_WEIGHTS, fields))
        if hasattr(self, "_sequence"):
            self._sequence[FXLMS_WEIGHTS.name] = 0

    def write_raw(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """One serialized message of an extra topic (at or after the ticks written)."""
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")
        cid = self._extra[topic]
        self._sequence[topic] += 1
        header = MESSAGE_HEADER.pack(0x05, MESSAGE_HEADER.size - 9 + len(data), cid,
                                      self._sequence[topic] % 2**32, log_time_ns, log_time_ns)
        self._storage.write_block(header + data, [(cid, np.array([log_time_ns], np.uint64),
                                                  np.array([0], np.uint64))])

    def write_config(self, topic: str, text: str, log_time_ns: int = 0) -> None:
        """The settings of /rig/config or /fxlms/config (contract.run_config), checked: as
        their latched message and in the metadata's custom_data; once per topic."""
        run_config.decode(topic, text, f"settings for bag {self.path}")
        if topic in self._extra:
            raise ValueError(f"{topic} is written once per bag")
        spec = next(s for s in run_config.CONFIG_TOPICS if s.name == topic)
        self._extra[topic] = self._storage.add_topic(spec)
        self._sequence[topic] = 0
        message = TYPESTORE.types[spec.msgtype](data=text)
        self.write_raw(topic, log_time_ns, bytes(TYPESTORE.serialize_cdr(message, spec.msgtype)))
        self._storage.set_custom_data(run_config.CUSTOM_DATA[topic], text)

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        ids = {name: c.channel for name, c in self._channels.items()} | self._extra
        return {name: self._storage.count(cid) for name, cid in ids.items()}

    def _check(self, batch: TickBatch) -> None:
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")
        if not isinstance(batch, TickBatch):
            raise ValueError(f"write() needs a TickBatch, got {type(batch).__name__}")
        if batch.mesh.shape[1] != len(self.mesh_fields):
            raise ValueError(
                f"TickBatch.mesh: need {len(self.mesh_fields)} columns (mesh_fields), "
                f"got {batch.mesh.shape[1]}"
            )
        if batch.weights is not None:
            if self.weight_fields is None:
                raise ValueError("TickBatch.weights given but the writer has no weight_fields")
            if batch.weights.shape[1] != len(self.weight_fields):
                raise ValueError(
                    f"TickBatch.weights: need {len(self.weight_fields)} columns "
                    f"(weight_fields), got {batch.weights.shape[1]}"
                )
        if len(batch) and batch.time_ns[0] < self._last_time:
            raise ValueError(
                f"TickBatch.time_ns starts at {batch.time_ns[0]} ns, before the last "
                f"tick written ({self._last_time} ns): times must not decrease"
            )

    def _next_sequence(self, name: str, n: int) -> np.ndarray:
        # MCAP sequence: per-channel counter from 1 (as publishers count), so gaps show.
        first = self._sequence[name]
        self._sequence[name] += n
        return np.arange(first + 1, first + n + 1, dtype=np.uint64) % 2**32

    def write(self, batch: TickBatch) -> None:
        """Write all ticks of `batch` (and its weights, in time order) to the bag."""
        self._check(batch)
        n, t = len(batch), batch.time_ns
        if n == 0:
            return
        values = tick_values(batch)
        w_rows, w_time, w_pos = self._weight_rows(batch)
        storage = self._storage
        tick_len, w_len = len(self._tick_template), w_rows.shape[1]
        a = 0
        while a < n:  # one block per chunk: its rows stay in cache while filled
            b = min(n, a + max(1, (CHUNK_BYTES - storage.pending_bytes) // tick_len))
            rows = self._tick_rows(t, values, a, b)
            j0, j1 = np.searchsorted(w_pos, [a, b], side="right")
            pieces: list[np.ndarray] = []
            cursor = 0
            for j in range(j0, j1):
                pieces += [rows[cursor : w_pos[j] - a], w_rows[j]]
                cursor = int(w_pos[j] - a)
            pieces.append(rows[cursor:])
            ticks = np.arange(b - a)
            row_start = ticks * tick_len + w_len * np.searchsorted(
                w_pos[j0:j1] - a, ticks, side="right"
            )
            index = [(c.channel, t[a:b], row_start + c.base) for c in self._tick_channels]
            if j1 > j0:
                w_offsets = (w_pos[j0:j1] - a) * tick_len + np.arange(j1 - j0) * w_len
                w_id = self._channels[FXLMS_WEIGHTS.name].channel
                index.append((w_id, w_time[j0:j1], w_offsets))
            storage.write_block(b"".join(pieces), index)
            a = b
        self._last_time = int(t[-1])

    def _tick_rows(
        self, t: np.ndarray, values: Mapping[str, Mapping[str, np.ndarray]], a: int, b: int
    ) -> np.ndarray:
        """Ticks a..b-1 as MCAP records, one tick per row (in a reused buffer)."""
        if len(self._buffer) < b - a:
            self._buffer = np.empty((b - a, len(self._tick_template)), dtype=np.uint8)
        rows = self._buffer[: b - a]
        rows[:] = self._tick_template
        for c, dtype in zip(self._tick_channels, self._tick_dtypes, strict=True):
            rec = rows.view(dtype)[:, 0]
            rec["sequence"] = self._next_sequence(c.spec.name, b - a)
            rec["log_time"] = rec["publish_time"] = t[a:b]
            tick_values = {path: v[a:b] for path, v in values[c.spec.name].items()}
            fill_fields(rec, c.template.stamp_offset, t[a:b], tick_values)
        return rows

    def _weight_rows(self, batch: TickBatch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Weights as MCAP records, their times, and the tick index each one follows + 1."""
        if batch.weights is None or not len(batch.weights):
            return np.empty((0, 0), np.uint8), np.empty(0, np.int64), np.empty(0, np.int64)
        w = self._channels[FXLMS_WEIGHTS.name]
        w_time = cast(np.ndarray, batch.weights_time_ns)
        w_rows = np.empty((len(w_time), len(w.record)), dtype=np.uint8)
        w_rows[:] = np.frombuffer(w.record, np.uint8)
        rec = w_rows.view(record_dtype(w.template, 0, len(w.record)))[:, 0]
        rec["sequence"] = self._next_sequence(FXLMS_WEIGHTS.name, len(w_time))
        rec["log_time"] = rec["publish_time"] = w_time
        rec["data"] = batch.weights
        # A weight row goes right after the last tick at or before its time.
        return w_rows, w_time, np.searchsorted(batch.time_ns, w_time, side="right")

    def close_chunk(self) -> None:
        """Write what is buffered to disk as a complete chunk now (a recorder's timer): a
        killed writer loses at most what came after the last closed chunk."""
        self._storage.close_chunk()

    def abort(self) -> None:
        """After a write error (disk full): close the file as it is, without a summary;
        the closed chunks on disk stay readable by `gear-whine bag repair`."""
        if self._closed:
            return
        self._closed = True
        self._storage.abort()

    def close(self) -> None:
        """Finalise the bag (chunk, index, summary, metadata.yaml); safe to call twice."""
        if not self._closed:
            self._closed = True
            self._storage.close()

    def __enter__(self) -> RigBagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Unlike rosbags' Writer (which aborts and leaves no index or metadata.yaml),
        # finalise on errors too: a simulation that fails late keeps its recording.
        self.close()
