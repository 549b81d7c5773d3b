"""Serving the simulated firmware to other programs (host side: it bridges OS ptys, sockets
and python-can's virtual bus to a Sitl; it is not firmware).

- ``PtySerialServer``: the host UART on a pty (``armctl sim --serial pty``)
- ``TcpSerialServer``: the host UART on 127.0.0.1:PORT (``armctl sim --serial tcp:PORT``)
- ``SlcanPtyServer``: an SLCAN USB-CAN adapter on a pty (``armctl sim --can slcan-pty``)
- ``VirtualCanServer``: the CAN bus on a python-can virtual channel, in this process

Each paces simulated time to the wall clock. ``make_sim`` builds the Sitl / SitlBus.
"""

from __future__ import annotations

from hostlink.simserve.base import SimServer, make_sim

__all__ = ["SimServer", "make_sim", "PtySerialServer", "TcpSerialServer", "SlcanPtyServer", "VirtualCanServer"]


def __getattr__(name: str):  # lazy: importing the package opens nothing and loads no backend
    if name in ("PtySerialServer", "TcpSerialServer"):
        from hostlink.simserve import serial_server

        return getattr(serial_server, name)
    if name == "SlcanPtyServer":
        from hostlink.simserve.slcan_server import SlcanPtyServer

        return SlcanPtyServer
    if name == "VirtualCanServer":
        from hostlink.simserve.virtual_can import VirtualCanServer

        return VirtualCanServer
    raise AttributeError(name)
