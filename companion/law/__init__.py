"""The guidance law: pure, the same on the aircraft and in every simulator.

``(own state, peers, params, time) -> command``, nothing else: no I/O, no clock, no threads, no
pymavlink/mavsdk/jsbsim (tests/test_layout.py enforces it). SI units and radians inside; names carry
their units at the boundaries.

- :mod:`.params`: the paper's parameters and the derived geometry (``LawParams``), validated;
  ``ConfigError``, the project's one-line bad-input error.
- :mod:`.types`: ``OwnState``, ``PeerState``, ``Command``, ``Mode``.
- :mod:`.geometry`: corridors, safety circles, arcs, the Decision Point.
- :mod:`.fsm`: ``CoordinationLaw``, the five-state machine and its priority rules; :mod:`.circle` its
  ON_CIRCLE part; :mod:`.state` its memory and the peer rules both strategies share.
- :mod:`.fast`, :mod:`.fast_rules`: the ``fast`` strategy (``coordination.strategy: fast``).
"""
from .fsm import CoordinationLaw

__all__ = ["CoordinationLaw"]
