"""A minimal Foxglove WebSocket client for the tests: RFC 6455 over a plain socket.

Only what a Foxglove viewer does to watch topics: the handshake offering the
subprotocols the Foxglove app offers (``foxglove.sdk.v1``, the name foxglove-sdk
servers require, and the older ``foxglove.websocket.v1``, the same protocol), the
server's serverInfo and advertise text messages, a ``subscribe``, and the binary frames:
messageData (opcode 0x01: uint32 subscription id, uint64 log time [ns], payload) and
time (0x02: uint64 [ns]). Little endian, as the protocol specifies.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import socket
import struct
import time
from dataclasses import dataclass

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
_GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"  # RFC 6455, section 1.3
OP_TEXT, OP_BINARY, OP_CLOSE, OP_PING = 0x1, 0x2, 0x8, 0x9
MESSAGE_DATA, TIME = 0x01, 0x02


@dataclass(frozen=True)
class MessageData:
    subscription: int
    log_time: int
    payload: bytes


class FoxgloveClient:
    """One connection; every read is bounded by `timeout` seconds."""

    def __init__(self, port: int, host: str = "127.0.0.1", timeout: float = 10.0) -> None:
        self.timeout = timeout
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.buffer = b""
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                           "Sec-WebSocket-Version: 13\r\n"
                           f"Sec-WebSocket-Protocol: {', '.join(SUBPROTOCOLS)}\r\n\r\n").encode())
        while b"\r\n\r\n" not in self.buffer:
            self._fill()
        head, self.buffer = self.buffer.split(b"\r\n\r\n", 1)
        lines = head.decode().split("\r\n")
        headers = {k.strip().lower(): v.strip() for k, v in
                   (line.split(":", 1) for line in lines[1:])}
        accept = base64.b64encode(hashlib.sha1((key + _GUID).encode()).digest()).decode()
        if not lines[0].startswith("HTTP/1.1 101") or headers.get("sec-websocket-accept") != accept:
            raise ConnectionError(f"handshake refused: {head!r}")
        self.subprotocol = headers.get("sec-websocket-protocol")

    def _fill(self) -> None:
        chunk = self.sock.recv(65536)
        if not chunk:
            raise ConnectionError("server closed the connection")
        self.buffer += chunk

    def _send(self, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)  # a client masks every frame (RFC 6455, 5.3)
        n = len(payload)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + masked)

    @staticmethod
    def _header(buf: bytes) -> tuple[int, int] | None:
        """(header length incl. any mask, payload length) of the buffered frame, if known."""
        if len(buf) < 2:
            return None
        n, at = buf[1] & 0x7F, 2
        if n == 126:
            if len(buf) < 4:
                return None
            n, at = struct.unpack_from(">H", buf, 2)[0], 4
        elif n == 127:
            if len(buf) < 10:
                return None
            n, at = struct.unpack_from(">Q", buf, 2)[0], 10
        return at + (4 if buf[1] & 0x80 else 0), n

    def _next_frame(self) -> tuple[int, bytes]:
        """One whole frame: (first byte, unmasked payload).

        Nothing is taken from the buffer before the frame is complete, so a read that
        times out (a test's short socket timeout) loses no bytes: the next call resumes.
        """
        while (size := self._header(self.buffer)) is None or \
                len(self.buffer) < size[0] + size[1]:
            self._fill()
        head, n = size
        buf, self.buffer = self.buffer[:head + n], self.buffer[head + n:]
        payload = buf[head:]
        if buf[1] & 0x80:  # masked (servers do not mask, but the RFC allows reading it)
            mask = buf[head - 4:head]
            payload = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        return buf[0], payload

    def frame(self) -> tuple[int, bytes]:
        """The next complete data message (fragments joined): (opcode, payload)."""
        opcode, parts = None, []
        while True:
            b0, payload = self._next_frame()
            op = b0 & 0x0F
            if op == OP_PING:
                self._send(0xA, payload)  # pong, or the server may drop us
                continue
            if op == OP_CLOSE:
                raise ConnectionError("server sent close")
            if op >= 0x8:
                continue  # pong or reserved control frames
            opcode = op if op else opcode  # 0 = continuation of the message so far
            parts.append(payload)
            if b0 & 0x80:
                return opcode, b"".join(parts)

    def json(self) -> dict:
        """The next text message, parsed (binary messages before it are skipped)."""
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            opcode, payload = self.frame()
            if opcode == OP_TEXT:
                return json.loads(payload)
        raise TimeoutError("no text message")

    def subscribe(self, channel_ids: dict[int, int]) -> None:
        """Subscribe {subscription id: channel id}."""
        self._send(OP_TEXT, json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sid, "channelId": cid} for sid, cid in channel_ids.items()]}).encode())

    def binary(self) -> bytes:
        """The next binary message (text messages before it are skipped)."""
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            opcode, payload = self.frame()
            if opcode == OP_BINARY:
                return payload
        raise TimeoutError("no binary message")

    def message_data(self, count: int) -> tuple[list[MessageData], list[int]]:
        """The next `count` messageData frames and the time frames seen meanwhile."""
        messages, times = [], []
        deadline = time.monotonic() + self.timeout
        while len(messages) < count:
            if time.monotonic() > deadline:
                raise TimeoutError(f"{len(messages)} of {count} messages")
            body = self.binary()
            if body[0] == MESSAGE_DATA:
                sid, log_time = struct.unpack_from("<IQ", body, 1)
                messages.append(MessageData(sid, log_time, body[13:]))
            elif body[0] == TIME:
                times.append(struct.unpack_from("<Q", body, 1)[0])
        return messages, times

    def wait_time(self, timestamp: int) -> list[int]:
        """Read time frames until the server's time reaches `timestamp` [ns]; all seen."""
        times: list[int] = []
        deadline = time.monotonic() + self.timeout
        while not times or times[-1] < timestamp:
            if time.monotonic() > deadline:
                raise TimeoutError(f"server time {times[-1:]} never reached {timestamp}")
            body = self.binary()
            if body[0] == TIME:
                times.append(struct.unpack_from("<Q", body, 1)[0])
        return times

    def close(self) -> None:
        self.sock.close()
