"""The fault campaign's UDP proxy on one aircraft's autopilot link (sitl/faults.py): cuts the link
on demand, records every setpoint the companion sends and samples the autopilot's clock."""
from __future__ import annotations

import selectors
import socket
import threading


def _gpi_times_ms(data: bytes) -> list[int]:
    """``time_boot_ms`` of every GLOBAL_POSITION_INT (id 33) in one datagram, read from the frame
    headers (MAVLink 1 and 2, signed or not) without a full parse: the proxy's clock samples."""
    out, i, n = [], 0, len(data)
    while i + 8 <= n:
        if data[i] == 0xFD:
            ln, flags = data[i + 1], data[i + 2]
            msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16 if i + 10 <= n else -1
            payload, size = data[i + 10:i + 10 + ln], 12 + ln + (13 if flags & 1 else 0)
        elif data[i] == 0xFE:
            ln = data[i + 1]
            msgid, payload, size = data[i + 5], data[i + 6:i + 6 + ln], 8 + ln
        else:
            i += 1
            continue
        if msgid == 33:
            out.append(int.from_bytes((bytes(payload[:4]) + b"\0\0\0\0")[:4], "little"))
        i += size
    return out


class LinkProxy:
    """UDP proxy companion <-> autopilot for one aircraft. ``up`` False silences both directions.

    JSBSim imitation (``sitl_port``): the SITL listens there, the companion sends to :attr:`port`
    (``udpout``). Real ArduPlane (``autopilot_client_port``): ArduPlane's SERIAL1 is a UDP client of
    that port, which the proxy binds, and the companion listens on :attr:`port` (``udpin``).
    :attr:`uri` is the companion's autopilot URI either way.

    Records ``(sim time, time_boot_ms s, forwarded)`` of every SET_ATTITUDE_TARGET the companion
    sends in :attr:`sent`, also while the link is down (then not forwarded: what the companion still
    commanded), ``(sim time, time_boot_ms s)`` of those forwarded in :attr:`setpoints`,
    and ``(sim time, time_boot_ms s)`` of the autopilot's GLOBAL_POSITION_INT twice a sim second
    (:meth:`ap_at` maps harness time to the autopilot's clock: the same on the imitation, the
    boot clock on ArduPlane)."""

    def __init__(self, sitl_port: int | None, sim_time, autopilot_client_port: int | None = None):
        from pymavlink.dialects.v20 import ardupilotmega as mav
        from sitl.ports import free_udp_port
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)   # the companion's side
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)    # the autopilot's side
        self.front.bind(("127.0.0.1", 0))
        if autopilot_client_port is None:
            self.back.bind(("127.0.0.1", 0))
            self.port = self.front.getsockname()[1]
            self.uri = f"udpout:127.0.0.1:{self.port}"
            self.to_autopilot, self.to_companion = ("127.0.0.1", sitl_port), None     # the companion: learnt
        else:
            self.back.bind(("127.0.0.1", autopilot_client_port))
            self.port = free_udp_port()
            self.uri = f"udpin:127.0.0.1:{self.port}"
            self.to_autopilot, self.to_companion = None, ("127.0.0.1", self.port)     # the autopilot: learnt
        self._learn_companion = autopilot_client_port is None
        self.sim_time = sim_time
        self.up = True          # both directions
        self.downlink = True    # autopilot -> companion only
        self.sent: list[tuple[float, float, bool]] = []
        self.setpoints: list[tuple[float, float]] = []
        self.ap_clock: list[tuple[float, float]] = []
        self._mav = mav
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def ap_at(self, sim_s: float) -> float:
        """The autopilot's clock (s) at harness time ``sim_s``, from the last sample before it."""
        best = None
        for s_, tb in self.ap_clock:
            if s_ <= sim_s:
                best = (s_, tb)
            else:
                break
        if best is None:
            best = self.ap_clock[0] if self.ap_clock else (sim_s, sim_s)
        return best[1] + (sim_s - best[0])

    def _run(self):
        sel = selectors.DefaultSelector()
        sel.register(self.front, selectors.EVENT_READ, "f")
        sel.register(self.back, selectors.EVENT_READ, "b")
        while not self._stop.is_set():
            for key, _ in sel.select(0.05):
                try:
                    data, addr = key.fileobj.recvfrom(65535)
                except OSError:
                    continue
                up = self.up
                if key.data == "f":
                    parser = self._mav.MAVLink(None)        # one parse per datagram
                    try:
                        msgs = parser.parse_buffer(data) or []
                    except Exception:  # noqa: BLE001 - the proxy only observes
                        msgs = []
                    for m in msgs:
                        if m.get_type() == "SET_ATTITUDE_TARGET":
                            rec = (self.sim_time(), m.time_boot_ms / 1000.0)
                            self.sent.append((*rec, up))
                            if up:
                                self.setpoints.append(rec)
                    if up:
                        if self._learn_companion:
                            self.to_companion = addr
                        if self.to_autopilot:
                            self.back.sendto(data, self.to_autopilot)
                else:
                    if not self._learn_companion:
                        self.to_autopilot = addr
                    t = self.sim_time()
                    if not self.ap_clock or t - self.ap_clock[-1][0] >= 0.5:
                        ms = _gpi_times_ms(data)
                        if ms:
                            self.ap_clock.append((t, ms[-1] / 1000.0))
                    if up and self.downlink and self.to_companion:
                        self.front.sendto(data, self.to_companion)

    def close(self):
        self._stop.set()
        self._th.join(2)
        self.front.close()
        self.back.close()
