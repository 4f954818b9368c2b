"""Helpers for the Foxglove tests (not a test module).

* :class:`FoxgloveClient`: the Foxglove app's protocol library (npm ``@foxglove/ws-protocol``)
  driven by node (``test/foxglove_client/client.js``): JSON commands in, every server event out,
  collected by a thread; ``wait_for(predicate, timeout)``.
* :func:`client_script`: installs the client's npm packages on first use (``npm ci``); the test
  is skipped, saying why, when node or npm is missing.
* :func:`raw_connect`: an independent minimal client of the documented protocol on a bare
  socket (handshake, subscribe), for clients that stop reading or vanish.
* :func:`listening_sockets`: the TCP sockets a process listens on, from /proc/net/tcp{,6}.
* :func:`decode`: CDR decoded by rosbags (an independent decoder).
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest

CLIENT_DIR = Path(__file__).resolve().parent / "foxglove_client"
SUBPROTOCOL = "foxglove.sdk.v1"


def client_script() -> Path:
    """``client.js`` with its npm packages installed (skip when node/npm are missing)."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("node and npm are needed for the Foxglove client (@foxglove/ws-protocol)")
    if not (CLIENT_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        proc = subprocess.run(
            [npm, "ci", "--no-audit", "--no-fund", "--loglevel=error"],
            cwd=CLIENT_DIR,
            capture_output=True,
            text=True,
            timeout=300,
        )
        if proc.returncode != 0:
            pytest.skip(f"npm ci of the Foxglove test client failed: {proc.stderr.strip()[-500:]}")
    return CLIENT_DIR / "client.js"


class FoxgloveClient:
    """One node process running client.js against ``url``."""

    def __init__(self, url: str):
        self.proc = subprocess.Popen(
            ["node", str(client_script()), url],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        self.events: list[dict[str, Any]] = []
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                ev = json.loads(line)
            except ValueError:
                continue
            with self._cond:
                self.events.append(ev)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def send(self, **cmd: Any) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()

    def of(self, event: str) -> list[dict[str, Any]]:
        with self._cond:
            return [e for e in self.events if e.get("event") == event]

    def wait_for(self, predicate, timeout: float, what: str) -> Any:
        """Wait until ``predicate(self)`` is truthy; its value."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                value = predicate(self)
                if value:
                    return value
                if self.proc.poll() is not None and not self._reader.is_alive():
                    err = self.proc.stderr.read() if self.proc.stderr else ""
                    raise AssertionError(f"client exited before {what}: {err[-2000:]}")
                left = deadline - time.monotonic()
                if left <= 0:
                    tail = [e for e in self.events if e.get("event") != "message"][-10:]
                    raise AssertionError(f"timed out after {timeout} s waiting for {what}: {tail}")
                self._cond.wait(timeout=min(left, 0.2))

    def wait_event(self, event: str, timeout: float = 20.0, **match: Any) -> dict[str, Any]:
        def find(c: FoxgloveClient):
            for e in c.events:
                if e.get("event") == event and all(e.get(k) == v for k, v in match.items()):
                    return e
            return None

        return self.wait_for(find, timeout, f"{event} {match}")

    def messages(self, topic: str | None = None) -> list[dict[str, Any]]:
        return [m for m in self.of("message") if topic is None or m["topic"] == topic]

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.send(op="close")
                self.proc.wait(timeout=5)
            except (OSError, ValueError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(timeout=5)
        self._reader.join(timeout=5)


def data_of(message: dict[str, Any]) -> bytes:
    return base64.b64decode(message["data"])


# ---- an independent minimal client on a bare socket ------------------------------------------
def raw_connect(port: int, host: str = "127.0.0.1", timeout: float = 10.0) -> socket.socket:
    """A WebSocket connection (subprotocol foxglove.sdk.v1) after the HTTP upgrade."""
    s = socket.create_connection((host, port), timeout=timeout)
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (
            f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n"
        ).encode()
    )
    head = b""
    while not head.endswith(b"\r\n\r\n"):  # byte by byte: the frames after it stay unread
        chunk = s.recv(1)
        if not chunk:
            raise ConnectionError("closed during the WebSocket handshake")
        head += chunk
    status = head.split(b"\r\n", 1)[0]
    if b" 101 " not in status:
        raise ConnectionError(f"handshake refused: {status!r}")
    return s


def raw_send_json(s: socket.socket, obj: Any) -> None:
    """One masked text frame (RFC 6455 5.2) with ``obj`` as JSON."""
    data = json.dumps(obj).encode()
    mask = os.urandom(4)
    n = len(data)
    if n < 126:
        head = bytes([0x81, 0x80 | n])
    elif n < 1 << 16:
        head = bytes([0x81, 0x80 | 126]) + struct.pack(">H", n)
    else:
        head = bytes([0x81, 0x80 | 127]) + struct.pack(">Q", n)
    s.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))


def _recv_exact(s: socket.socket, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        chunk = s.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("closed")
        buf += chunk
    return buf


def raw_read_frame(s: socket.socket) -> tuple[int, bytes]:
    """(opcode, payload) of the next frame from the server (unmasked, RFC 6455 5.2)."""
    b0, b1 = _recv_exact(s, 2)
    n = b1 & 0x7F
    if n == 126:
        n = struct.unpack(">H", _recv_exact(s, 2))[0]
    elif n == 127:
        n = struct.unpack(">Q", _recv_exact(s, 8))[0]
    return b0 & 0x0F, _recv_exact(s, n)


def raw_subscribe_all(s: socket.socket, n_channels: int) -> list[int]:
    """Wait for ``n_channels`` advertised channels, subscribe to them all; their ids."""
    ids: list[int] = []
    while len(ids) < n_channels:
        opcode, payload = raw_read_frame(s)
        if opcode == 1:
            msg = json.loads(payload)
            if msg.get("op") == "advertise":
                ids += [ch["id"] for ch in msg["channels"]]
    subs = [{"id": k, "channelId": cid} for k, cid in enumerate(ids, 1)]
    raw_send_json(s, {"op": "subscribe", "subscriptions": subs})
    return ids


class Drain(threading.Thread):
    """Reads and discards everything a raw connection receives (a client that keeps up)."""

    def __init__(self, s: socket.socket):
        super().__init__(daemon=True)
        self.s, self.bytes = s, 0

    def run(self) -> None:
        self.s.settimeout(1.0)
        while True:
            try:
                chunk = self.s.recv(1 << 16)
            except TimeoutError:
                continue
            except OSError:
                return
            if not chunk:
                return
            self.bytes += len(chunk)


# ---- sockets of a process --------------------------------------------------------------------
def _socket_inodes(pid: int) -> set[int]:
    out = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            out.add(int(target[8:-1]))
    return out


def _addr(hex_addr: str, v6: bool) -> str:
    if not v6:
        return socket.inet_ntop(socket.AF_INET, struct.pack("<I", int(hex_addr, 16)))
    raw = bytes.fromhex(hex_addr)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def listening_sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket process ``pid`` listens on."""
    inodes = _socket_inodes(pid)
    found = []
    for name, v6 in (("tcp", False), ("tcp6", True)):
        path = Path(f"/proc/net/{name}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            f = line.split()
            local, state, inode = f[1], f[3], int(f[9])
            if state == "0A" and inode in inodes:  # TCP_LISTEN
                host, port = local.split(":")
                found.append((_addr(host, v6), int(port, 16)))
    return found


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


# ---- an independent CDR decoder --------------------------------------------------------------
_TYPESTORE = None


def typestore():
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        ts = get_typestore(Stores.ROS2_JAZZY)
        ts.register(
            get_types_from_msg("bool success\nstring message\n", "mc_ros_test/msg/ServiceResponse")
        )
        _TYPESTORE = ts
    return _TYPESTORE


def decode(data: bytes, msgtype: str) -> Any:
    return typestore().deserialize_cdr(data, msgtype)
