"""The simulated firmware's host UART served on an OS pty or a loopback TCP socket.

pty: ``os.openpty()``; the slave side is put in raw mode (no echo, no line editing), and the
server keeps its own slave fd open so a client can close and reopen the port without the
master seeing EIO. TCP: 127.0.0.1 only, TCP_NODELAY on every connection (Nagle would add tens
of milliseconds per round trip); one client at a time, a new connection replaces the old.

Bytes the MCU sends while nobody is reading are dropped once the OS buffer is full, as a real
UART's are: counted in ``stats["dropped_tx"]``.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import termios
import tty
from typing import Any

from hostlink.simserve.base import SimServer


class PtySerialServer(SimServer):
    def __init__(self, sim: Any) -> None:
        super().__init__(sim)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave, termios.TCSANOW)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self.banner = f"pty: {self.path}"

    def _wait_input(self, timeout_s: float) -> None:
        ready, _, _ = select.select([self._master], [], [], timeout_s)
        if not ready:
            return
        try:
            data = os.read(self._master, 4096)
        except BlockingIOError:
            return
        except OSError as exc:  # EIO: no slave open (cannot happen while we hold one)
            if exc.errno != errno.EIO:
                raise
            return
        if data:
            self.stats["rx_bytes"] += len(data)
            self.sim.uart_host_write(data)

    def _forward_output(self) -> None:
        data = self.sim.uart_host_read()
        if not data:
            return
        try:
            n = os.write(self._master, data)
        except BlockingIOError:
            n = 0
        self.stats["tx_bytes"] += n
        self.stats["dropped_tx"] += len(data) - n

    def _close(self) -> None:
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass


class TcpSerialServer(SimServer):
    def __init__(self, sim: Any, port: int = 0, host: str = "127.0.0.1") -> None:
        super().__init__(sim)
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError("the simulator serves on the loopback interface only (127.0.0.1)")
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", port))
        self._listener.listen(4)
        self._listener.setblocking(False)
        self.port = self._listener.getsockname()[1]
        self.url = f"socket://127.0.0.1:{self.port}"
        self.banner = f"tcp: 127.0.0.1:{self.port}"
        self._conn: socket.socket | None = None
        self.connections = 0

    def _accept(self) -> None:
        try:
            conn, _ = self._listener.accept()
        except BlockingIOError:
            return
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setblocking(False)
        if self._conn is not None:
            self._conn.close()
        self._conn = conn
        self.connections += 1

    def _wait_input(self, timeout_s: float) -> None:
        fds: list[socket.socket] = [self._listener] + ([self._conn] if self._conn else [])
        ready, _, _ = select.select(fds, [], [], timeout_s)
        if self._listener in ready:
            self._accept()
        if self._conn is not None and self._conn in ready:
            try:
                data = self._conn.recv(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                data = b""
            if not data:  # the client closed
                self._conn.close()
                self._conn = None
                return
            self.stats["rx_bytes"] += len(data)
            self.sim.uart_host_write(data)

    def _forward_output(self) -> None:
        data = self.sim.uart_host_read()
        if not data:
            return
        if self._conn is None:
            self.stats["dropped_tx"] += len(data)
            return
        try:
            n = self._conn.send(data)
        except BlockingIOError:
            n = 0
        except OSError:
            self._conn.close()
            self._conn, n = None, 0
        self.stats["tx_bytes"] += n
        self.stats["dropped_tx"] += len(data) - n

    def _close(self) -> None:
        if self._conn is not None:
            self._conn.close()
        self._listener.close()
