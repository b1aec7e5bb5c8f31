"""Everything that talks to the autopilot (runs on the aircraft): the interface (:mod:`.base`), the
ArduPlane backend (:mod:`.ardupilot`, pymavlink: :mod:`.link`, :mod:`.intake`, :mod:`.setpoints`)
and the PX4 backend (:mod:`.px4`, MAVSDK: :mod:`.px4_setpoints`). Backends are imported lazily:
MAVSDK is loaded only on the PX4 path."""
from .base import (Action, Autopilot, AutopilotInfo, AutopilotRefused, AutopilotState,  # noqa: F401
                   Engagement)
