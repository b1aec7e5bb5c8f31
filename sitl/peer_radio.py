"""The peer radio for tests and SITL: a UDP relay on 127.0.0.1 standing in for the mesh radio.

Each companion (``relay:HOST:PORT`` transport) sends its datagrams here; the relay forwards each one
to every other registered companion (never back to its sender), and can impose

- packet loss (``loss``, a probability per delivery, from a seeded RNG: repeatable),
- latency (``latency_s``, a delay queue),
- a range limit (``range_m``: a delivery is dropped when the sender's and the receiver's last-known
  positions are farther apart). Positions come from ``position_of(sysid) -> (x_m, y_m) | None``
  when given (e.g. SITL truth), else from the coordination message (circle-frame metres) or the
  GLOBAL_POSITION_INT (lat/lon) passing through. A delivery whose distance is unknown is forwarded.

A client registers by sending anything (an empty datagram registers without being forwarded); its
sysid is learnt from the MAVLink header of its packets. Clients silent for ``client_timeout_s`` are
forgotten. Hostile bytes are forwarded like any radio would and never crash the relay.

Bounded: at most ``max_clients`` registered addresses (a datagram from one more address is dropped,
``dropped_clients``) and at most ``max_queue`` deliveries waiting (more are dropped,
``dropped_queue``). Drops are counted in :meth:`PeerRadio.stats` and logged on stderr (at most
one line a second).

CLI: ``python -m sitl.peer_radio --port 14600 --loss 0.1 --latency-ms 50 --range-m 2000``
(``add_arguments`` / ``run`` let ``orbit radio`` reuse it).
"""
from __future__ import annotations

import argparse
import heapq
import math
import random
import selectors
import socket
import sys
import threading
import time
from typing import Callable

from companion.peers import (MSG_ID_DEBUG_FLOAT_ARRAY, MSG_ID_GLOBAL_POSITION_INT, OrbitMessage,
                               decode_global_position, decode_orbit, parse_datagram)

_EARTH_RADIUS_M = 6371008.8
_RECV_SIZE = 65536


def _latlon_distance_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Great-circle (haversine) distance between two (lat_deg, lon_deg)."""
    la1, lo1, la2, lo2 = map(math.radians, (a[0], a[1], b[0], b[1]))
    h = math.sin((la2 - la1) / 2) ** 2 + math.cos(la1) * math.cos(la2) * math.sin((lo2 - lo1) / 2) ** 2
    return 2 * _EARTH_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


class PeerRadio:
    """A lossy, delayed, range-limited UDP relay. Use as a context manager or ``start()``/``stop()``."""

    def __init__(self, bind: tuple[str, int] = ("127.0.0.1", 0), range_m: float | None = None,
                 loss: float = 0.0, latency_s: float = 0.0, seed: int = 1,
                 position_of: Callable[[int], tuple[float, float] | None] | None = None,
                 client_timeout_s: float = 60.0, max_clients: int = 64, max_queue: int = 10_000):
        if not (isinstance(loss, (int, float)) and 0.0 <= loss <= 1.0):
            raise ValueError(f"loss must lie in [0, 1], got {loss!r}")
        if not (isinstance(latency_s, (int, float)) and math.isfinite(latency_s) and latency_s >= 0.0):
            raise ValueError(f"latency_s must be >= 0, got {latency_s!r}")
        if range_m is not None and not (math.isfinite(range_m) and range_m > 0.0):
            raise ValueError(f"range_m must be > 0 or None, got {range_m!r}")
        if not (isinstance(max_clients, int) and max_clients >= 1):
            raise ValueError(f"max_clients must be an integer >= 1, got {max_clients!r}")
        if not (isinstance(max_queue, int) and max_queue >= 1):
            raise ValueError(f"max_queue must be an integer >= 1, got {max_queue!r}")
        self.max_clients = max_clients
        self.max_queue = max_queue
        self._last_drop_log = -1e9
        self.range_m = range_m
        self.loss = float(loss)
        self.latency_s = float(latency_s)
        self.client_timeout_s = float(client_timeout_s)
        self._position_of = position_of
        self._rng = random.Random(seed)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(bind)
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self._clients: dict[tuple[str, int], tuple[int | None, float]] = {}  # addr -> (sysid, last heard)
        self._xy: dict[int, tuple[float, float]] = {}
        self._latlon: dict[int, tuple[float, float]] = {}
        self._queue: list[tuple[float, int, tuple[str, int], bytes]] = []
        self._n = 0
        self._lock = threading.Lock()
        self._counters = dict(received=0, forwarded=0, dropped_loss=0, dropped_range=0, unparsed=0, send_errors=0,
                              dropped_clients=0, dropped_queue=0)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ lifecycle

    @property
    def address(self) -> tuple[str, int]:
        """The bound (host, port); with port 0 the OS picked it."""
        return self._sock.getsockname()

    @property
    def uri(self) -> str:
        host, port = self.address
        return f"relay:{host}:{port}"

    def start(self) -> "PeerRadio":
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="peer-radio", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._sock.close()

    def __enter__(self) -> "PeerRadio":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def stats(self) -> dict[str, int]:
        """received, forwarded (deliveries), dropped_loss, dropped_range, unparsed, send_errors,
        dropped_clients, dropped_queue, clients, queued."""
        with self._lock:
            out = dict(self._counters)
            out["clients"] = len(self._clients)
            out["queued"] = len(self._queue)
        return out

    def clients(self) -> dict[tuple[str, int], int | None]:
        """Registered client addresses and the sysid learnt for each (None until one was seen)."""
        with self._lock:
            return {a: s for a, (s, _) in self._clients.items()}

    # ------------------------------------------------------------------ worker

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._sock, selectors.EVENT_READ)
        try:
            while not self._stop.is_set():
                timeout = 0.05
                if self._queue:
                    timeout = max(0.0, min(timeout, self._queue[0][0] - time.monotonic()))
                if sel.select(timeout):
                    self._receive_ready()
                self._flush(time.monotonic())
        except Exception as exc:  # never die silently; keep the reason for the operator
            print(f"peer-radio: worker stopped: {exc!r}", file=sys.stderr)
        finally:
            sel.close()

    def _receive_ready(self) -> None:
        for _ in range(1000):
            try:
                data, addr = self._sock.recvfrom(_RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue
            try:
                self._handle(data, addr, time.monotonic())
            except Exception:  # hostile bytes or a bug: count, never crash
                with self._lock:
                    self._counters["unparsed"] += 1

    def _handle(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        with self._lock:
            old = self._clients.get(addr)
            if old is None:
                for a in [a for a, (_, t) in self._clients.items() if now - t > self.client_timeout_s]:
                    del self._clients[a]
                if len(self._clients) >= self.max_clients:
                    self._counters["dropped_clients"] += 1
                    self._log_drop(now)
                    return
        sysid = self._learn(data)
        with self._lock:
            self._clients[addr] = (sysid if sysid is not None else (old[0] if old else None), now)
            for a in [a for a, (_, t) in self._clients.items() if now - t > self.client_timeout_s]:
                del self._clients[a]
            if not data:
                return  # registration only
            self._counters["received"] += 1
            if sysid is None:
                self._counters["unparsed"] += 1
            src = self._clients[addr][0]
            receivers = sorted(a for a in self._clients if a != addr)
            for dst in receivers:
                if self.range_m is not None:
                    d = self._distance(src, self._clients[dst][0])
                    if d is not None and d > self.range_m:
                        self._counters["dropped_range"] += 1
                        continue
                if self.loss > 0.0 and self._rng.random() < self.loss:
                    self._counters["dropped_loss"] += 1
                    continue
                if len(self._queue) >= self.max_queue:
                    self._counters["dropped_queue"] += 1
                    self._log_drop(now)
                    continue
                self._n += 1
                heapq.heappush(self._queue, (now + self.latency_s, self._n, dst, data))

    def _log_drop(self, now: float) -> None:
        """One stderr line a second at most (lock held)."""
        if now - self._last_drop_log >= 1.0:
            self._last_drop_log = now
            c = self._counters
            print(f"peer-radio: dropping: {c['dropped_clients']} datagrams from clients beyond {self.max_clients}, "
                  f"{c['dropped_queue']} deliveries beyond a queue of {self.max_queue}", file=sys.stderr, flush=True)

    def _learn(self, data: bytes) -> int | None:
        """The sysid of the first valid MAVLink message in ``data``; records positions seen."""
        sysid = None
        for msg in parse_datagram(data):
            sid = msg.get_srcSystem()
            if sysid is None:
                sysid = sid
            mid = msg.get_msgId()
            if mid == MSG_ID_DEBUG_FLOAT_ARRAY:
                m = decode_orbit(msg)
                if isinstance(m, OrbitMessage):
                    self._xy[sid] = (m.x_m, m.y_m)
            elif mid == MSG_ID_GLOBAL_POSITION_INT:
                g = decode_global_position(msg)
                if not isinstance(g, str):
                    self._latlon[sid] = (g.lat_deg, g.lon_deg)
        return sysid

    def _distance(self, a: int | None, b: int | None) -> float | None:
        if a is None or b is None:
            return None
        if self._position_of is not None:
            try:
                pa, pb = self._position_of(a), self._position_of(b)
            except Exception:
                pa = pb = None
            if pa is not None and pb is not None:
                return math.hypot(pa[0] - pb[0], pa[1] - pb[1])
        if a in self._xy and b in self._xy:
            (xa, ya), (xb, yb) = self._xy[a], self._xy[b]
            return math.hypot(xa - xb, ya - yb)
        if a in self._latlon and b in self._latlon:
            return _latlon_distance_m(self._latlon[a], self._latlon[b])
        return None

    def _flush(self, now: float) -> None:
        while True:
            with self._lock:
                if not self._queue or self._queue[0][0] > now:
                    return
                _, _, dst, data = heapq.heappop(self._queue)
            try:
                self._sock.sendto(data, dst)
                ok = True
            except OSError:
                ok = False
            with self._lock:
                self._counters["forwarded" if ok else "send_errors"] += 1


# ----------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    from companion.argcheck import integer, real
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=integer(0, 65535, example="14600"), default=14600,
                        help="UDP port to bind (default 14600; 0 = any)")
    parser.add_argument("--loss", type=real(0, 1, example="0.1"), default=0.0,
                        help="probability a delivery is lost, 0..1")
    parser.add_argument("--latency-ms", type=real(0, 60000, example="50"), default=0.0,
                        help="delay of every delivery, ms")
    parser.add_argument("--range-m", type=real(0, None, lo_open=True, example="2000"), default=None,
                        help="drop deliveries between UAVs farther apart, m")
    parser.add_argument("--seed", type=integer(example="1"), default=1, help="loss RNG seed (repeatable runs)")
    parser.add_argument("--max-clients", type=integer(1, 1_000_000, example="64"), default=64,
                        help="most registered clients (default 64)")
    parser.add_argument("--max-queue", type=integer(1, 10_000_000, example="10000"), default=10_000,
                        help="most deliveries waiting (default 10000)")
    parser.add_argument("--stats-interval-s", type=real(0, 86400, example="10"), default=10.0,
                        help="print counters this often (0 = never)")
    parser.add_argument("--duration-s", type=real(0, None, lo_open=True, example="600"), default=None,
                        help="stop after this long (default: until Ctrl-C)")
    return parser


def run(args: argparse.Namespace) -> int:
    try:
        radio = PeerRadio(bind=(args.host, args.port), range_m=args.range_m, loss=args.loss,
                          latency_s=args.latency_ms / 1000.0, seed=args.seed, max_clients=args.max_clients,
                          max_queue=args.max_queue)
    except OSError as exc:
        print(f"orbit radio: error: --host/--port: cannot bind {args.host}:{args.port}: "
              f"{exc.strerror or exc} (fix: a free port, on an address of this host)", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"orbit radio: error: {' '.join(str(exc).split())} (fix: see 'orbit radio --help')", file=sys.stderr)
        return 2
    host, port = radio.address
    print(f"peer-radio: relaying on {host}:{port} (companion transport URI: relay:{host}:{port}); "
          f"loss {args.loss:g}, latency {args.latency_ms:g} ms, range "
          f"{'unlimited' if args.range_m is None else f'{args.range_m:g} m'}", flush=True)
    start = last = time.monotonic()
    try:
        with radio:
            while args.duration_s is None or time.monotonic() - start < args.duration_s:
                time.sleep(0.1)
                if args.stats_interval_s and time.monotonic() - last >= args.stats_interval_s:
                    last = time.monotonic()
                    print("peer-radio: " + ", ".join(f"{k} {v}" for k, v in radio.stats().items()), flush=True)
    except KeyboardInterrupt:
        pass
    print("peer-radio: stopped; " + ", ".join(f"{k} {v}" for k, v in radio.stats().items()), flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = add_arguments(argparse.ArgumentParser(prog="python -m sitl.peer_radio", description=__doc__.split("\n")[0]))
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
