"""STATUSTEXT over 50 bytes reaches a ground station whole: MAVLink 2 chunks (id, chunk_seq)."""
import os
import socket

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from companion.autopilot.link import AutopilotLink  # noqa: E402
from sitl.ports import free_udp_port  # noqa: E402


def _texts(sock, parser, n):
    out = []
    sock.settimeout(2.0)
    while len(out) < n:
        data, _ = sock.recvfrom(4096)
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "STATUSTEXT":
                out.append(m)
    return out


def test_that_a_long_statustext_is_sent_in_chunks_a_receiver_can_join():
    port = free_udp_port()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", port))
    link = AutopilotLink(f"udpout:127.0.0.1:{port}", 7, 7)
    parser = mavlink.MAVLink(None)
    try:
        short = "ORB7: ready"
        long = "ORB7: refused: ROLL_LIMIT_DEG 20 < 31.5 deg needed (omega_max 0.15 rad/s at v_max 24)"   # 85 bytes
        exact = "x" * 100
        link.statustext(short)
        link.statustext(long)
        link.statustext(exact)
        got = _texts(rx, parser, 1 + 2 + 3)
    finally:
        link.close()
        rx.close()
    assert got[0].text == short and got[0].id == 0
    a, b = got[1:3]
    assert a.id == b.id != 0 and (a.chunk_seq, b.chunk_seq) == (0, 1)
    assert a.text + b.text == long
    c = got[3:6]
    assert len({m.id for m in c}) == 1 and c[0].id not in (0, a.id)
    assert [m.chunk_seq for m in c] == [0, 1, 2] and c[2].text == ""     # an empty chunk ends a 100-byte text
    assert "".join(m.text for m in c) == exact
