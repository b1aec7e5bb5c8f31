"""The peer bus (runs on the aircraft): how companions exchange their coordination state over
MAVLink 2. :mod:`.codec` (the ORBIT message and GLOBAL_POSITION_INT, limits, signing clock),
:mod:`.transports` (UDP broadcast, multicast, loopback relay, in-memory), :mod:`.uri` (transport
URIs), :mod:`.bus` (:class:`PeerBus`: validation, peer tracking, rates). See PEERBUS.md."""
from .codec import (ANGLE_LIMIT_RAD, CANDIDATE_CONFIRM, COMPONENT_ID, GlobalPosition, MAX_SEQ_STEP,
                    MSG_ID_DEBUG_FLOAT_ARRAY, MSG_ID_GLOBAL_POSITION_INT, ORBIT_FIELDS, ORBIT_FORMAT_VERSION,
                    ORBIT_NAME, OrbitMessage, POSITION_LIMIT_M, PeerBusError, PeerEvent, PeerRecord, PeerStats,
                    Published, RESTART_GAP, SEQ_MODULO, SIGNING_WINDOW_S, SPEED_LIMIT_MPS, Slot, check_orbit_values,
                    decode_global_position, decode_orbit, orbit_payload, parse_datagram, signing_clock_now)  # noqa: F401
from .transports import (MemoryHub, MemoryTransport, RelayTransport, Transport, UdpBroadcastTransport,
                         UdpMulticastTransport)  # noqa: F401
from .uri import TransportSpec, make_transport, parse_transport_uri  # noqa: F401
from .bus import PeerBus  # noqa: F401
from companion.law.types import Mode  # noqa: F401  (the peers' FSM states, as the bus reports them)
