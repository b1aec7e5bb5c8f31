"""The law's memory and the peer rules both strategies share: the priority order, where a peer counts
on the circle, which peers are seen. Pure."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

from .geometry import wrap_2pi
from .types import Mode, PeerState

NAN = float("nan")
# The states as module constants for the per-tick code: on Python 3.11 ``Mode.X`` (an attribute of an
# Enum class) costs about 0.1 us, a global a fifth of that.
_INITIAL_LOITER, _CRUISE, _COLLISION_AVOIDANCE, _FINAL_APPROACH, _ON_CIRCLE = (
    Mode.INITIAL_LOITER, Mode.CRUISE, Mode.COLLISION_AVOIDANCE, Mode.FINAL_APPROACH, Mode.ON_CIRCLE)
#: a fresh law rejoins the circle directly only when flying within this of its tangent (rad)
REJOIN_HEADING_RAD = 0.5


@dataclass
class Memory:
    """What the FSM remembers between ticks. Plain data: copy it to snapshot the law."""

    mode: Mode = Mode.INITIAL_LOITER
    reason: str = "start"
    started: bool = False
    exiting: bool = False          # flying out before the initial loiter (started too near the circle)
    leave_armed: bool = False      # the Leave Point test may fire (set once the heading test is negative)
    anchor_x: float = NAN          # safety-circle centre / corridor start (see PeerState)
    anchor_y: float = NAN
    line_phi: float = NAN          # polar angle of the radial cruise line
    turned: float = 0.0            # turn accumulated in the current loiter (rad)
    loiter_cx: float = NAN         # centre of the ground circle flown while loitering / in the final turn
    loiter_cy: float = NAN
    last_theta: float = NAN
    last_t: float = NAN
    lead_m: float = 0.0            # distance flown since the last tick: thresholds fire one step early
    ca_cause: str = ""             # "corridor" | "clearance"
    ca_loops: int = 0              # collision-avoidance loops flown so far (all causes)
    fa_turning: bool = False       # past the FCP, in the final right turn
    slot_alpha0: float = NAN       # virtual leader: alpha(t) = slot_alpha0 + omega_c * (t - slot_t0)
    slot_t0: float = NAN
    blockers: tuple[int, ...] = ()


def priority_key(anchor_x_m: float, anchor_y_m: float, uav_id: int, doc_tie_m: float) -> tuple:
    """Sort key of the priority rule: smaller key goes first.

    Smaller DOC (distance of the anchor to the centre) first; DOCs in the same ``doc_tie_m``
    bucket are equal, and then the greater corridor heading in [0, 2 pi) goes first; then the
    smaller id. A strict total order, so no chain of yields can close on itself (no chain deadlock).
    """
    doc = math.hypot(anchor_x_m, anchor_y_m)
    bucket = math.floor(doc / doc_tie_m) if doc_tie_m > 0.0 else doc
    heading = wrap_2pi(math.atan2(-anchor_y_m, -anchor_x_m))
    return (bucket, -heading, uav_id)


def circle_angle(j: PeerState) -> float | None:
    """Where a peer counts on the circle: its polar angle once on it, its slot when committed to its
    final approach (where it will be on arrival), None otherwise."""
    if j.mode is _ON_CIRCLE:
        return math.atan2(j.y_m, j.x_m)
    if j.mode is _FINAL_APPROACH and math.isfinite(j.slot_rad):
        return j.slot_rad
    return None


def visible(own_x_m: float, own_y_m: float, peers: Iterable[PeerState], range_m: float,
            own_id: int | None = None) -> list[PeerState]:
    """The peers within detection range (ourselves excluded); the others are not seen."""
    r2 = range_m * range_m
    return [p for p in peers
            if p.uav_id != own_id and (p.x_m - own_x_m) ** 2 + (p.y_m - own_y_m) ** 2 <= r2]
