"""Peer-bus transport URIs: ``relay:HOST:PORT``, ``udp-bcast:...``, ``udp-mcast:GROUP:PORT[?options]``,
parsed without opening a socket (:func:`parse_transport_uri`) and opened with :func:`make_transport`."""
from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field
from urllib.parse import parse_qsl

from .codec import PeerBusError
from .transports import RelayTransport, Transport, UdpBroadcastTransport, UdpMulticastTransport


@dataclass(frozen=True)
class TransportSpec:
    """A parsed transport URI (no socket opened)."""

    kind: str  # "udp-bcast" | "udp-mcast" | "relay"
    host: str
    port: int
    options: dict = field(default_factory=dict)


def _port(text: str, uri: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise PeerBusError(f"transport {uri!r}: port {text!r} is not a number (e.g. udp-bcast:14600)") from None
    if not 1 <= port <= 65535:
        raise PeerBusError(f"transport {uri!r}: port {port} outside 1..65535")
    return port


def _ipv4(text: str, uri: str) -> ipaddress.IPv4Address:
    try:
        return ipaddress.IPv4Address(text)
    except ValueError:
        raise PeerBusError(f"transport {uri!r}: {text!r} is not an IPv4 address") from None


def parse_transport_uri(uri: str) -> TransportSpec:
    """Parse ``udp-bcast:PORT``, ``udp-bcast:ADDR:PORT``, ``udp-mcast:GROUP:PORT[?ttl=1&loop=1&iface=A]``
    or ``relay:HOST:PORT``. Raises :class:`PeerBusError` naming the problem."""
    if not isinstance(uri, str) or ":" not in uri:
        raise PeerBusError(f"transport {uri!r}: expected udp-bcast:PORT, udp-mcast:GROUP:PORT or relay:HOST:PORT")
    base, _, query = uri.partition("?")
    kind, _, rest = base.partition(":")
    parts = rest.split(":")
    options = dict(parse_qsl(query, keep_blank_values=True))
    if kind == "udp-bcast":
        if len(parts) == 1:
            host, port = "255.255.255.255", _port(parts[0], uri)
        elif len(parts) == 2:
            host, port = str(_ipv4(parts[0], uri)), _port(parts[1], uri)
        else:
            raise PeerBusError(f"transport {uri!r}: expected udp-bcast:PORT or udp-bcast:ADDR:PORT")
        if options:
            raise PeerBusError(f"transport {uri!r}: udp-bcast takes no options")
        return TransportSpec(kind, host, port, {})
    if kind == "udp-mcast":
        if len(parts) != 2:
            raise PeerBusError(f"transport {uri!r}: expected udp-mcast:GROUP:PORT")
        group = _ipv4(parts[0], uri)
        if not group.is_multicast:
            raise PeerBusError(f"transport {uri!r}: {group} is not a multicast group (224.0.0.0/4)")
        unknown = set(options) - {"ttl", "loop", "iface"}
        if unknown:
            raise PeerBusError(f"transport {uri!r}: unknown option(s) {sorted(unknown)}; use ttl, loop, iface")
        opts: dict = {"ttl": 1, "loopback": True, "iface": None}
        if "ttl" in options:
            try:
                opts["ttl"] = int(options["ttl"])
            except ValueError:
                raise PeerBusError(f"transport {uri!r}: ttl must be an integer") from None
            if not 1 <= opts["ttl"] <= 255:
                raise PeerBusError(f"transport {uri!r}: ttl outside 1..255")
        if "loop" in options:
            if options["loop"] not in ("0", "1"):
                raise PeerBusError(f"transport {uri!r}: loop must be 0 or 1")
            opts["loopback"] = options["loop"] == "1"
        if "iface" in options:
            opts["iface"] = str(_ipv4(options["iface"], uri))
        return TransportSpec(kind, str(group), _port(parts[1], uri), opts)
    if kind == "relay":
        if len(parts) != 2 or not parts[0]:
            raise PeerBusError(f"transport {uri!r}: expected relay:HOST:PORT (e.g. relay:127.0.0.1:14600)")
        if options:
            raise PeerBusError(f"transport {uri!r}: relay takes no options")
        return TransportSpec(kind, parts[0], _port(parts[1], uri), {})
    raise PeerBusError(f"transport {uri!r}: unknown kind {kind!r}; use udp-bcast, udp-mcast or relay")


def make_transport(uri: str) -> Transport:
    """Open the transport a URI names (see :func:`parse_transport_uri`)."""
    spec = parse_transport_uri(uri)
    if spec.kind == "udp-bcast":
        return UdpBroadcastTransport(spec.port, spec.host)
    if spec.kind == "udp-mcast":
        return UdpMulticastTransport(spec.host, spec.port, **spec.options)
    return RelayTransport(spec.host, spec.port)


# ----------------------------------------------------------------------------- the bus

