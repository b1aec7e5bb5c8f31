"""How the peer bus's datagrams move: UDP broadcast, UDP multicast, a loopback relay, and an
in-memory hub (tests). Each has ``send(bytes)``, ``recv_all() -> list[bytes]`` (never blocks,
bounded work per call) and ``close()``."""
from __future__ import annotations

import ipaddress
import socket
import struct
from typing import Callable, Protocol



class Transport(Protocol):
    """Moves datagrams. ``recv_all`` never blocks; ``send`` may raise OSError (the bus catches it)."""

    def send(self, data: bytes) -> None: ...

    def recv_all(self) -> list[bytes]: ...

    def close(self) -> None: ...


_RECV_SIZE = 4096       # MAVLink 2 frames are <= 280 bytes; bigger datagrams are garbage anyway
_RECV_MAX_PER_CALL = 2000  # bounded work per poll even under a flood


def _drain(sock: socket.socket, accept: Callable[[tuple], bool] | None = None) -> list[bytes]:
    out: list[bytes] = []
    for _ in range(_RECV_MAX_PER_CALL):
        try:
            data, addr = sock.recvfrom(_RECV_SIZE)
        except (BlockingIOError, InterruptedError):
            break
        except OSError:  # e.g. ECONNREFUSED reported from an earlier send; keep draining
            continue
        if accept is None or accept(addr):
            out.append(data)
    return out


class _SocketTransport:
    _sock: socket.socket
    _dest: tuple[str, int]

    def send(self, data: bytes) -> None:
        self._sock.sendto(bytes(data), self._dest)

    def recv_all(self) -> list[bytes]:
        return _drain(self._sock)

    def close(self) -> None:
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _reuse(sock: socket.socket) -> None:
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    if hasattr(socket, "SO_REUSEPORT"):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)


class UdpBroadcastTransport(_SocketTransport):
    """Field transport: UDP broadcast to ``broadcast_addr:port``; binds ``("", port)`` with
    SO_REUSEADDR/SO_REUSEPORT so several companions on one host share the port (broadcast datagrams
    are delivered to every bound socket). A companion hears its own datagrams; the bus drops them."""

    def __init__(self, port: int, broadcast_addr: str = "255.255.255.255"):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            _reuse(self._sock)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
            self._sock.bind(("", port))
            self._sock.setblocking(False)
        except OSError:
            self._sock.close()
            raise
        self._dest = (broadcast_addr, port)


class UdpMulticastTransport(_SocketTransport):
    """Field transport: UDP multicast to ``group:port``, TTL 1 by default (one hop: the mesh),
    loopback on by default so companions on one host hear each other."""

    def __init__(self, group: str, port: int, ttl: int = 1, loopback: bool = True, iface: str | None = None):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        try:
            _reuse(self._sock)
            self._sock.bind(("", port))
            local = socket.inet_aton(iface or "0.0.0.0")
            mreq = struct.pack("4s4s", socket.inet_aton(group), local)
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, int(ttl))
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1 if loopback else 0)
            if iface:
                self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, local)
            self._sock.setblocking(False)
        except OSError:
            self._sock.close()
            raise
        self._dest = (group, port)


class RelayTransport(_SocketTransport):
    """Test / SITL transport: every datagram goes to the peer-radio relay at ``host:port``; only
    datagrams coming from the relay's address are received. Registers with the relay at once by
    sending an empty datagram (the relay learns our sysid from the MAVLink header of later packets)."""

    def __init__(self, host: str, port: int, bind_host: str | None = None):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            relay_ip = socket.gethostbyname(host)
            if bind_host is None:
                bind_host = "127.0.0.1" if ipaddress.ip_address(relay_ip).is_loopback else "0.0.0.0"
            self._sock.bind((bind_host, 0))
            self._sock.setblocking(False)
            self._dest = (relay_ip, port)
            self._sock.sendto(b"", self._dest)
        except OSError:
            self._sock.close()
            raise

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def recv_all(self) -> list[bytes]:
        return _drain(self._sock, lambda addr: addr[0] == self._dest[0] and addr[1] == self._dest[1])


class MemoryHub:
    """An in-process loopback radio for unit tests: every transport hears every other one."""

    def __init__(self):
        self._queues: list[list[bytes]] = []

    def transport(self) -> "MemoryTransport":
        q: list[bytes] = []
        self._queues.append(q)
        return MemoryTransport(self, q)

    def _deliver(self, sender: list[bytes], data: bytes) -> None:
        for q in self._queues:
            if q is not sender:
                q.append(bytes(data))


class MemoryTransport:
    def __init__(self, hub: MemoryHub, queue: list[bytes]):
        self._hub, self._queue, self.closed = hub, queue, False

    def send(self, data: bytes) -> None:
        if self.closed:
            raise OSError("transport closed")
        self._hub._deliver(self._queue, data)

    def recv_all(self) -> list[bytes]:
        out, self._queue[:] = list(self._queue), []
        return out

    def close(self) -> None:
        self.closed = True

