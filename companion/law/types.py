"""The law's inputs and outputs. Plain slotted dataclasses, used as values (not frozen: a frozen
dataclass costs five times as much to make, and the simulator makes millions); SI units;
circle-centred East-North frame.

The frame: metres East (``x``) and North (``y``) of the objective circle's centre; headings are
math angles, radians counter-clockwise from East. MAVLink's NED / yaw-from-North is converted at
the edges (``theta = pi/2 - yaw``), never here.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass


class Mode(enum.IntEnum):
    """The states of the paper's Fig. 6. The integer is what goes on the wire (NAMED_VALUE_INT)."""

    INITIAL_LOITER = 0
    CRUISE = 1
    COLLISION_AVOIDANCE = 2
    FINAL_APPROACH = 3
    ON_CIRCLE = 4


@dataclass(slots=True)
class OwnState:
    """What the law needs of its own aircraft. ``theta_rad`` is the ground course (see README)."""

    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float


@dataclass(slots=True)
class PeerState:
    """What the law needs of a peer: exactly the content of the peer message (see companion.peerbus).

    - ``x_m, y_m, theta_rad``: the peer's position and course.
    - ``mode``: its FSM state.
    - ``anchor_x_m, anchor_y_m``: the centre of its safety circle and the start of its flight
      corridor. The current position while it flies straight (CRUISE, FINAL_APPROACH); the point
      where its loiter began while loitering (COLLISION_AVOIDANCE); its Leave Point in
      INITIAL_LOITER. Its corridor runs from the anchor to its FCP on the same radial line, so the
      anchor also gives its DOC and its corridor heading for the priority rule.
    - ``slot_rad``: the polar angle of its slot on the circle now (its virtual leader
      ``alpha(t)``), valid in FINAL_APPROACH and ON_CIRCLE; for a UAV still on its final
      approach it is ``alpha_arr - (path still to fly) / R_o``: where it would be had it already
      arrived. NaN otherwise.
    - ``v_mps``: its speed (the message's ``V_MPS``, its ground speed); NaN when unknown. Only the
      ``fast`` strategy reads it (to follow a UAV ahead on its corridor no faster than it flies).
    """

    uav_id: int
    x_m: float
    y_m: float
    theta_rad: float
    mode: Mode
    anchor_x_m: float
    anchor_y_m: float
    slot_rad: float
    v_mps: float = float("nan")


@dataclass(slots=True)
class Command:
    """The law's output for one tick."""

    mode: Mode
    v_mps: float
    omega_radps: float
    #: why the last transition happened (e.g. ``"leave point reached"``, ``"clearance blocked by 4"``)
    reason: str
    #: what the peers must learn of us (our peer message content), made by the law itself
    anchor_x_m: float
    anchor_y_m: float
    slot_rad: float
    #: True on the tick a transition (or a sub-step with a new reason: FCP, a repeated loop) happened
    transitioned: bool = False
