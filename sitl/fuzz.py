"""Fuzzers, one per input path (issue 9): seeded, bounded, each returning a dict of counts.

- :func:`fuzz_autopilot_link`: a real companion (``Companion.run`` in a thread, the same code as
  ``orbit companion``) over real UDP against :class:`~sitl.scripted_autopilot.ScriptedAutopilot`;
  the forged frames come from the autopilot's own address (a forger on the link; a few from another
  address) while the genuine telemetry flows.
- :func:`fuzz_peer_bus`: a :class:`~companion.peers.PeerBus` fed datagrams in-process (its
  transports only move bytes; ``poll`` parses each datagram afresh), signed or not, with a genuine
  peer publishing in between.
- :func:`fuzz_relay`: the peer radio (real UDP) with two genuine buses and a hostile socket.

The test suite runs each at 5,000 frames; ``tools/bench_fuzz.py`` at 100,000.
"""
from __future__ import annotations

import json
import math
import os
import random
import socket
import struct
import tempfile
import threading
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from companion.peers import MemoryHub, Mode, PeerBus, make_transport, orbit_payload  # noqa: E402
from sitl.peer_radio import PeerRadio  # noqa: E402
from sitl.scripted_autopilot import LOITER, ScriptedAutopilot  # noqa: E402

_TIME_OFFSETS_S = (-1e6, -1000.0, -20.0, -5.0, -0.5, 0.0, 0.05, 0.5, 2.0, 5.0, 1000.0, 4e6)
_POS_OFFSETS_M = (0.0, 10.0, 200.0, 5000.0, 3.0e6)


def _u32(rng):
    return rng.getrandbits(32)


def _mutate(rng: random.Random, frame: bytes) -> bytes:
    b = bytearray(frame)
    kind = rng.random()
    if kind < 0.4 and b:
        for _ in range(rng.randint(1, 3)):
            b[rng.randrange(len(b))] = rng.getrandbits(8)
    elif kind < 0.7:
        b = b[:rng.randrange(len(b) + 1)]
    else:
        b += bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 30)))
    return bytes(b)


def _weird_float(rng):
    return rng.choice((float("nan"), float("inf"), -float("inf"), 1e38, -1e38, 0.0, rng.uniform(-10, 10)))


class AutopilotFuzzer:
    """Hostile datagrams for the autopilot link, built around a scripted autopilot's genuine frames."""

    def __init__(self, ap: ScriptedAutopilot, seed: int):
        self.ap, self.rng = ap, random.Random(seed)
        self.enc = mav.MAVLink(None, srcSystem=ap.sysid, srcComponent=1)

    def _valid(self) -> bytes:
        rng, ap, e = self.rng, self.ap, self.enc
        k = rng.randrange(7)
        if k == 0:
            t = rng.choice((mav.MAV_TYPE_FIXED_WING, mav.MAV_TYPE_QUADROTOR, mav.MAV_TYPE_GCS, rng.randrange(40)))
            return e.heartbeat_encode(t, rng.choice((mav.MAV_AUTOPILOT_ARDUPILOTMEGA, rng.randrange(20))),
                                      rng.getrandbits(8), rng.choice((0, 5, 10, 11, LOITER, 13, _u32(rng))),
                                      rng.getrandbits(8)).pack(e)
        if k in (1, 2):
            x, y = ap.xy()
            d = rng.choice(_POS_OFFSETS_M)
            a = rng.uniform(-math.pi, math.pi)
            if rng.random() < 0.15:   # raw random integers
                t_ms = _u32(rng)
                return e.global_position_int_encode(t_ms, rng.randint(-2**31, 2**31 - 1), rng.randint(-2**31, 2**31 - 1),
                                                    rng.randint(-2**31, 2**31 - 1), rng.randint(-2**31, 2**31 - 1),
                                                    rng.randint(-32768, 32767), rng.randint(-32768, 32767),
                                                    rng.randint(-32768, 32767), rng.getrandbits(16)).pack(e)
            dt = rng.choice(_TIME_OFFSETS_S)
            if d < 50.0 and abs(dt) < 0.3:
                # the right place at the right time from the right address: indistinguishable from the
                # genuine frame by any content check (that needs MAVLink signing on the autopilot link)
                dt = rng.choice((-5.0, 0.5, 2.0))
            t = max(0.0, ap.t_s() + dt)
            return ap.position_frame(min(t, 4.29e6), (x + d * math.cos(a), y + d * math.sin(a)))
        if k == 3:
            return e.attitude_encode(_u32(rng), _weird_float(rng), _weird_float(rng), _weird_float(rng),
                                     _weird_float(rng), _weird_float(rng), _weird_float(rng)).pack(e)
        if k == 4:
            return e.command_ack_encode(rng.choice((mav.MAV_CMD_DO_SET_MODE, mav.MAV_CMD_GUIDED_CHANGE_SPEED,
                                                    mav.MAV_CMD_DO_REPOSITION, rng.getrandbits(16))),
                                        rng.randrange(10), 0, 0, rng.choice((0, 1, 255)), 191).pack(e)
        if k == 5:
            name = rng.choice((b"ROLL_LIMIT_DEG", b"AIRSPEED_MIN", b"AIRSPEED_MAX", b"X"))
            return e.param_value_encode(name, _weird_float(rng), 9, 1, 0).pack(e)
        return e.statustext_encode(rng.randrange(8), bytes(rng.getrandbits(8) for _ in range(50))).pack(e)

    def datagram(self) -> bytes:
        rng = self.rng
        r = rng.random()
        if r < 0.15:
            return bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 300)))
        if r < 0.35:
            # mutations of a replayed (2 s old) position, of a heartbeat, of a forged frame
            old = self.ap.position_frame(max(0.0, self.ap.t_s() - 2.0), self.ap.xy(max(0.0, self.ap.t_s() - 2.0)))
            return _mutate(rng, rng.choice((old, self.ap.heartbeat_frame(), self._valid())))
        if r < 0.45:
            return b"".join(self._valid() for _ in range(rng.randint(2, 4)))
        return self._valid()


def fuzz_autopilot_link(n_frames: int = 5000, seed: int = 1, rate_hz: float = 4000.0,
                        log_dir: str | os.PathLike | None = None) -> dict:
    """Forged/garbage datagrams into a running companion; counts what they caused."""
    from companion.process import Companion, Phase
    from companion.vehicle import parse_vehicle_config
    from sitl.ports import free_udp_port

    tmp = tempfile.TemporaryDirectory() if log_dir is None else None
    log = Path(tmp.name if tmp else log_dir)
    ap = ScriptedAutopilot(heartbeat_hz=4.0).start()
    cfg = parse_vehicle_config({
        "swarm": {"name": "fuzz"},
        "mission": {"circle_lat_deg": 47.0, "circle_lon_deg": 8.0, "radius_m": 400.0, "alt_m": 100.0},
        "airframe": {"v_c_mps": 18.0, "v_min_mps": 15.0, "v_max_mps": 22.0, "omega_max_radps": 0.15, "r_uav_m": 2.0},
        "coordination": {"clearance_c": 2.0}, "peers": {"uri": f"relay:127.0.0.1:{free_udp_port()}"},
        "guidance": {"rate_hz": 10}, "vehicles": [{"id": 1, "autopilot": ap.uri}]}, 1)
    comp = Companion(cfg, ap.uri, log_dir=str(log))
    errors: list[BaseException] = []
    accepted_t_ms: set[int] = set()
    judge = comp.ap.gate.judge

    def recording_judge(t_s, x_m, y_m, wall_s):   # instrumentation only: which frames were taken
        v = judge(t_s, x_m, y_m, wall_s)
        if v.action != "drop":
            accepted_t_ms.add(int(round(t_s * 1000)))
        return v

    comp.ap.gate.judge = recording_judge

    def loop():
        try:
            comp.run()
        except BaseException as exc:  # noqa: BLE001 - counted as a crash
            errors.append(exc)

    th = threading.Thread(target=loop, daemon=True)
    th.start()
    t_wall0 = time.monotonic()
    try:
        end = time.monotonic() + 20.0
        while not (comp.phase is Phase.ENGAGED and comp.ticks >= 5) and time.monotonic() < end:
            time.sleep(0.01)
        engaged_before = comp.phase is Phase.ENGAGED
        fz = AutopilotFuzzer(ap, seed)
        sent0, acc0, ticks0 = ap.positions_sent, comp.positions_accepted, comp.ticks
        accepted_t_ms.clear()
        t0 = time.monotonic()
        for i in range(n_frames):
            data = fz.datagram()
            (ap.inject_from_other if i % 20 == 0 else ap.inject)(data)
            if i % 50 == 49:   # pace: rate_hz datagrams per wall second
                lag = t0 + (i + 1) / rate_hz - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
        time.sleep(0.3)
        genuine_t = set(ap.genuine_t_ms[sent0:])
        genuine = len(genuine_t)
        accepted = comp.positions_accepted - acc0
        genuine_accepted = len(genuine_t & accepted_t_ms)
        ticks = comp.ticks - ticks0
        fuzz_s = time.monotonic() - t0
    finally:
        comp.stop_requested = True
        th.join(10)
        ap.close()
    dec = [json.loads(x) for x in (log / "decisions.jsonl").read_text().splitlines()]
    ev = [d["event"] for d in dec]
    out = {"path": "autopilot link (UDP, in-process companion)", "frames": n_frames, "seed": seed,
           "wall_s": round(fuzz_s, 2), "crashes": len(errors) + ev.count("internal_error"),
           "engaged_before": engaged_before, "engagements": ev.count("engaged") - 1,
           "disengagements": ev.count("disengaged"), "clock_faults": ev.count("clock_fault"),
           "genuine_positions": genuine, "genuine_accepted": genuine_accepted,
           "forged_accepted": accepted - genuine_accepted, "ticks": ticks,
           "link_rejections": dict(comp.link.rejected), "intake_rejections": dict(comp.rejected),
           "total_wall_s": round(time.monotonic() - t_wall0, 2)}
    if tmp:
        tmp.cleanup()
    return out


# ----------------------------------------------------------------------------- peer bus

_KEY = bytes(range(32))


def _state(rng=None, k=0):
    return dict(x_m=100.0 + k, y_m=-200.0, theta_rad=0.5, mode=Mode.CRUISE, anchor_x_m=90.0, anchor_y_m=-210.0,
                slot_rad=float("nan"), v_mps=20.0)


class _Inbox:
    def __init__(self):
        self.inbox: list[bytes] = []

    def send(self, data):
        pass

    def recv_all(self):
        out, self.inbox = self.inbox, []
        return out

    def close(self):
        pass


def _peer_datagram(rng: random.Random, genuine: list[bytes], sysid: int, signed: bool) -> bytes:
    r = rng.random()
    if r < 0.15:
        return bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 300)))
    if r < 0.35 and genuine:
        return _mutate(rng, rng.choice(genuine))
    if r < 0.45 and genuine:
        return rng.choice(genuine)                      # a replay
    e = mav.MAVLink(None, srcSystem=rng.choice((sysid, sysid, 0, 1, 99, rng.randrange(256))),
                    srcComponent=rng.choice((191, 191, 1, rng.randrange(256))))
    if signed and rng.random() < 0.5:                    # signed with a key we do not know
        e.signing.secret_key, e.signing.sign_outgoing = bytes([rng.getrandbits(8)]) * 32, True
        e.signing.timestamp = rng.choice((0, rng.getrandbits(47), (1 << 48) - 2))
    if rng.random() < 0.8:
        data = orbit_payload(seq=rng.getrandbits(24), mode=rng.randrange(5), x_m=-999.0, y_m=rng.uniform(-1e6, 1e6),
                             theta_rad=rng.uniform(-10, 10), anchor_x_m=0.0, anchor_y_m=0.0, slot_rad=float("nan"),
                             v_mps=rng.uniform(0, 200))
        if rng.random() < 0.3:
            data[rng.randrange(len(data))] = _weird_float(rng)
        return e.debug_float_array_encode(rng.getrandbits(64), rng.choice((b"ORBIT", b"ORBIX")),
                                          rng.choice((1, 1, 2)), data).pack(e)
    return e.global_position_int_encode(_u32(rng), rng.randint(-2**31, 2**31 - 1), rng.randint(-2**31, 2**31 - 1),
                                        0, 0, 0, 0, 0, rng.getrandbits(16)).pack(e)


def fuzz_peer_bus(n_frames: int = 5000, seed: int = 1, signed: bool = True) -> dict:
    """Hostile datagrams, 20 per genuine frame, into a bus; the genuine peer publishes at 5 Hz."""
    rng = random.Random(seed)
    t0 = time.monotonic()
    rx_t = _Inbox()
    tx = _Inbox()
    key = _KEY if signed else None
    sender = PeerBus(2, tx, signing_key=key)
    sent_frames: list[bytes] = []

    class _Cap:
        def send(self, data):
            sent_frames.append(bytes(data))

        def recv_all(self):
            return []

        def close(self):
            pass

    sender._transport = _Cap()
    bus = PeerBus(1, rx_t, signing_key=key, swarm_ids=[1, 2, 3])
    crashes, forged_seen, genuine = 0, 0, 0
    sim_t = 0.0
    per_genuine = 20
    for i in range(n_frames):
        if i % per_genuine == 0:
            sender.publish(time_s=sim_t, force=True, **_state(k=genuine))
            genuine += 1
            rx_t.inbox.append(sent_frames[-1])          # the genuine ORBIT frame
        rx_t.inbox.append(_peer_datagram(rng, sent_frames[-20:], 2, signed))
        try:
            bus.poll(sim_t)
            peers = bus.peers(sim_t)
        except Exception:  # noqa: BLE001 - the assertion counts it
            crashes += 1
            continue
        forged_seen += sum(1 for p in peers if p.uav_id == 2 and p.x_m == -999.0)   # the genuine peer impersonated
        sim_t += 0.2 / per_genuine
    st = bus.stats(sim_t).get(2)
    return {"path": f"peer bus ({'signed' if signed else 'unsigned'}, in-process)", "frames": n_frames, "seed": seed,
            "wall_s": round(time.monotonic() - t0, 2), "crashes": crashes, "genuine_frames": genuine,
            "genuine_accepted": 0 if st is None else st.received, "forged_state_polls": forged_seen,
            "other_peers_seen": sorted(i for i in bus.stats(sim_t) if i != 2),
            "rejections": bus.rejections()}


# ----------------------------------------------------------------------------- relay

def fuzz_relay(n_frames: int = 5000, seed: int = 1, rate_hz: float = 5000.0) -> dict:
    """Hostile datagrams at the peer radio (real UDP) while two genuine (signed) buses talk through it."""
    rng = random.Random(seed)
    t0 = time.monotonic()
    with PeerRadio() as radio:
        # signed buses: what b takes from sysid 2 is exactly a's (the bus's own defences are fuzzed above)
        a = PeerBus(2, make_transport(radio.uri), signing_key=_KEY)
        b = PeerBus(1, make_transport(radio.uri), signing_key=_KEY)
        hostile = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(3)]
        for s in hostile:
            s.bind(("127.0.0.1", 0))
        genuine_frames: list[bytes] = []
        enc = mav.MAVLink(None, srcSystem=2, srcComponent=191)
        genuine, sim_t, nonempty = 0, 0.0, 0
        try:
            deadline = time.monotonic() + 5
            while radio.stats()["clients"] < 2 and time.monotonic() < deadline:
                time.sleep(0.01)
            for i in range(n_frames):
                if i % 50 == 0:
                    a.publish(time_s=sim_t, force=True, **_state(k=genuine))
                    genuine += 1
                    sim_t += 0.2
                    genuine_frames.append(enc.debug_float_array_encode(
                        0, b"ORBIT", 1, orbit_payload(seq=i, **_state())).pack(enc))
                data = _peer_datagram(rng, genuine_frames[-5:], 2, False)
                nonempty += bool(data)   # an empty datagram only registers: the relay does not count it
                try:
                    rng.choice(hostile).sendto(data, radio.address)
                except OSError:
                    pass
                if i % 10 == 9:
                    b.poll(sim_t)
                    lag = t0 + (i + 1) / rate_hz - time.monotonic()
                    if lag > 0:
                        time.sleep(lag)
                    # flow control: at most ~30 datagrams in flight (a loopback socket buffer holds ~90),
                    # so the kernel never drops: this measures what the relay does with hostile bytes,
                    # not how fast a Python relay is
                    # (a datagram the kernel dropped anyway never arrives: stop waiting once nothing moves)
                    last, idle_until = -1, time.monotonic() + 0.05
                    while time.monotonic() < idle_until:
                        got = radio.stats()["received"]
                        if got >= nonempty + genuine - 30:
                            break
                        if got != last:
                            last, idle_until = got, time.monotonic() + 0.05
                        time.sleep(0.001)
                        b.poll(sim_t)
            deadline = time.monotonic() + 3
            while radio.stats()["received"] < n_frames * 0.99 and time.monotonic() < deadline:
                time.sleep(0.02)
            time.sleep(0.2)
            b.poll(sim_t)
            alive = radio._thread is not None and radio._thread.is_alive()
            st = b.stats(sim_t).get(2)
            stats = radio.stats()
            rej = b.rejections()
        finally:
            for s in hostile:
                s.close()
            a.close(), b.close()
    return {"path": "peer relay (UDP)", "frames": n_frames, "seed": seed, "wall_s": round(time.monotonic() - t0, 2),
            "crashes": 0 if alive else 1, "genuine_frames": genuine,
            "genuine_received_by_peer": 0 if st is None else st.received, "peer_rejections": rej, "relay": stats}


__all__ = ["fuzz_autopilot_link", "fuzz_peer_bus", "fuzz_relay", "AutopilotFuzzer"]
