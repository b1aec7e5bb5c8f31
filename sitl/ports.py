"""Free UDP ports on 127.0.0.1 for SITL swarms and tests (aircraft i on base + 10 i).

A port is handed out to be bound later, often by another process (a companion's ``udpin``, which a
real ArduPlane's SERIAL1 then sends to). A port the kernel picked (bind to port 0) lies in its
ephemeral range, where every UDP client socket opened meanwhile, an ArduPlane's own among them, may
get it first: CI saw a companion refused ``Address already in use`` that way. So ports are drawn
below that range, where the kernel never assigns one, tested free by a bind, and never handed out
twice by one process.
"""
from __future__ import annotations

import os
import random
import socket
import time

#: the lowest port drawn; below it lie well-known services' registered ports
_LOW = 20000
_given: set[int] = set()
_rng_of: dict[int, random.Random] = {}


def _rng() -> random.Random:
    """This process's generator (a forked child draws its own sequence, not its parent's)."""
    pid = os.getpid()
    if pid not in _rng_of:
        _rng_of.clear()
        _rng_of[pid] = random.Random(pid ^ int(time.time() * 1000))
    return _rng_of[pid]


def _ephemeral_low() -> int:
    """The first port of the kernel's ephemeral range (Linux: 32768 unless configured)."""
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as fh:
            return int(fh.read().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def _bindable(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 free right now, outside the kernel's ephemeral range, not handed out before."""
    high = _ephemeral_low() - 1
    if high - _LOW >= 1000:
        for _ in range(500):
            port = _rng().randrange(_LOW, high + 1)
            if port not in _given and _bindable(port):
                _given.add(port)
                return port
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:   # no room below: the kernel's pick
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    _given.add(port)
    return port


def free_port_block(n: int, stride: int = 10) -> int:
    """A base port such that base + stride*i (i < n) are all free UDP ports right now (drawn as
    :func:`free_udp_port` draws, below the ephemeral range where there is room)."""
    high = _ephemeral_low() - 1
    top = high if high - _LOW >= stride * n + 1000 else 60000
    for _ in range(200):
        base = _rng().randrange(_LOW, top - stride * n)
        ports = [base + stride * i for i in range(n)]
        if any(p in _given for p in ports):
            continue
        socks = []
        try:
            for p in ports:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", p))
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
        _given.update(ports)
        return base
    raise RuntimeError("no free block of UDP ports")
