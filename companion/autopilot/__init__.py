"""The autopilot interface (:mod:`.base`) and its backends: :mod:`.px4` (PX4 on MAVSDK). The
ArduPlane backend is today's ``companion/process.py`` + ``companion/link.py`` (pymavlink); see the
mapping in :mod:`.base`. Backends are imported lazily: MAVSDK is loaded only on the PX4 path."""
from .base import (Action, Autopilot, AutopilotInfo, AutopilotRefused, AutopilotState,  # noqa: F401
                   Engagement)
