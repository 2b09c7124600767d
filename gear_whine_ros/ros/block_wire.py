"""Block messages (transport.py's layouts) as serialized CDR bytes, both ways, fast.

A std_msgs/Float64MultiArray ends with its data sequence, so a block of n rows is a
fixed prefix (the layout: labels, sizes, strides, data_offset, the sequence's length
and alignment) followed by the n x columns doubles. The prefix comes from rosbags'
serializer (its padding bytes are zero, where rclpy leaves them uninitialised: every
process makes the same bytes); encoding is prefix + the array's bytes, and a received
message with the expected prefix is read with one numpy view. Any other
serialization of the same layout (another publisher) is deserialised and its layout
checked field by field; anything else is refused (None).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from gear_whine_ros.bag.cdr_template import TYPESTORE
from gear_whine_ros.contract.topics import layout_label

MAX_ROWS = 100_000  # a block message longer than this is not one of ours
MAX_CACHED = 16  # prefixes kept, of as many row counts


class BlockWire:
    """Serialized messages of one block layout: rows of `kind`, named columns."""

    def __init__(self, kind: str, columns: Sequence[str]) -> None:
        self.kind = kind
        self.columns = tuple(columns)
        self.label = layout_label(self.columns)
        # The prefix of n rows is that of one row with its three counts (rows, stride,
        # the data's length) times n: found once by comparing one row's with two rows'.
        one, two = self._serialized_prefix(1), self._serialized_prefix(2)
        self._one = one
        self._counts = [(i, int.from_bytes(one[i:i + 4], "little"))
                        for i in range(0, len(one), 4) if one[i:i + 4] != two[i:i + 4]]
        self._prefixes: dict[int, bytes] = {}
        if len(one) != len(two) or len(self._counts) != 3 or self._prefix(2) != two:
            raise AssertionError(f"{kind} block: unexpected CDR layout")
        self.prefix_size = len(one)

    def message(self, rows: np.ndarray) -> Float64MultiArray:
        """The message object of rows (n, columns)."""
        n, c = rows.shape
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(label=self.kind, size=n, stride=n * c),
                          MultiArrayDimension(label=self.label, size=c, stride=c)]
        msg.layout.data_offset = 0
        msg.data = np.ascontiguousarray(rows, dtype=np.float64).ravel()
        return msg

    def _serialized_prefix(self, n: int) -> bytes:
        """rosbags' serialization of n zero rows, without the rows."""
        t = TYPESTORE.types
        c = len(self.columns)
        dims = [t["std_msgs/msg/MultiArrayDimension"](self.kind, n, n * c),
                t["std_msgs/msg/MultiArrayDimension"](self.label, c, c)]
        msg = t["std_msgs/msg/Float64MultiArray"](t["std_msgs/msg/MultiArrayLayout"](
            dims, 0), np.zeros(n * c))
        data = bytes(TYPESTORE.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))
        return data[: len(data) - 8 * n * c]

    def _prefix(self, n: int) -> bytes:
        prefix = self._prefixes.get(n)
        if prefix is None:
            patched = bytearray(self._one)
            for offset, count in self._counts:
                patched[offset:offset + 4] = (count * n).to_bytes(4, "little")
            prefix = bytes(patched)
            if len(self._prefixes) < MAX_CACHED:  # the few sizes a graph sends
                self._prefixes[n] = prefix
        return prefix

    def encode(self, rows: np.ndarray) -> bytes:
        """The serialized message of rows (n, columns) [little-endian CDR]."""
        rows = np.asarray(rows, dtype="<f8")
        if rows.ndim != 2 or rows.shape[1] != len(self.columns) or len(rows) == 0:
            raise ValueError(f"{self.kind} block: need (n >= 1, {len(self.columns)}) rows, "
                             f"got {rows.shape}")
        return self._prefix(len(rows)) + rows.tobytes()

    def decode(self, data: bytes) -> np.ndarray | None:
        """The rows (n, columns) of a serialized block, None if it is not one."""
        c = len(self.columns)
        n, rest = divmod(len(data) - self.prefix_size, 8 * c)
        if rest == 0 and 1 <= n <= MAX_ROWS and data[: self.prefix_size] == self._prefix(n):
            return np.frombuffer(data, dtype="<f8", offset=self.prefix_size).reshape(n, c)
        return self._slow(data)

    def _slow(self, data: bytes) -> np.ndarray | None:
        try:
            msg = deserialize_message(data, Float64MultiArray)
        except Exception:  # any decoding failure: not a block
            return None
        dims = msg.layout.dim
        c = len(self.columns)
        if (len(dims) != 2 or dims[0].label != self.kind or dims[1].label != self.label
                or msg.layout.data_offset != 0 or dims[1].size != c):
            return None
        n = dims[0].size
        if n < 1 or len(msg.data) != n * c:
            return None
        return np.asarray(msg.data, dtype=np.float64).reshape(n, c)


