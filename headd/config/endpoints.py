"""Zenoh endpoints as headd takes them: the protocols of its Zenoh build, HOST:PORT or a
socket path."""

from __future__ import annotations

import ipaddress
import re

# The link protocols of the Zenoh build headd runs on (serial and vsock are not built in):
# the network ones take HOST:PORT, unixsock-stream a socket path.
ZENOH_NETWORK_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
ZENOH_PROTOCOLS = (*ZENOH_NETWORK_PROTOCOLS, "unixsock-stream")
MAX_ENDPOINTS = 16                 # per list: more is a mistake, not a deployment
_HOST_LABEL = re.compile(r"[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?")
_SUN_PATH_MAX = 107                # an AF_UNIX path, less its terminating NUL

ENDPOINT = ("a Zenoh endpoint PROTOCOL/HOST:PORT (PROTOCOL " + ", ".join(ZENOH_NETWORK_PROTOCOLS)
            + "; PORT 1-65535; an IPv6 HOST in []) or unixsock-stream//PATH")


def endpoint_problem(endpoint: str) -> str | None:
    """Why ``endpoint`` is not a Zenoh endpoint headd can use, or None.

    ``PROTOCOL/ADDRESS``, optionally followed by ``?metadata`` and ``#config`` as Zenoh
    writes them."""
    proto, sep, rest = endpoint.partition("/")
    if not sep:
        return "no PROTOCOL/ in front"
    if proto not in ZENOH_PROTOCOLS:
        return f"protocol {proto!r} is not one of {', '.join(ZENOH_PROTOCOLS)}"
    address = re.split(r"[?#]", rest, maxsplit=1)[0]
    if proto == "unixsock-stream":
        if not address.startswith("/") or len(address.encode()) > _SUN_PATH_MAX:
            return f"a unix socket needs an absolute path of at most {_SUN_PATH_MAX} bytes"
        return None
    host, sep, port = address.rpartition(":")
    if not sep or not host:
        return "no HOST:PORT"
    if not (port.isascii() and port.isdigit()) or not 1 <= int(port) <= 65535:
        return f"port {port!r} is not in 1-65535"
    return _host_problem(host)


def _host_problem(host: str) -> str | None:
    """Why ``host`` (of HOST:PORT) is not a host name or address, or None."""
    if host.startswith("[") and host.endswith("]"):
        try:
            ipaddress.IPv6Address(host[1:-1])
        except ValueError:
            return f"host {host} is not an IPv6 address"
        return None
    if re.fullmatch(r"[0-9.]+", host):
        try:
            ipaddress.IPv4Address(host)
        except ValueError:
            return f"host {host!r} is not an IPv4 address"
        return None
    labels = host.split(".")
    if len(host) > 253 or not all(_HOST_LABEL.fullmatch(label) for label in labels):
        return f"host {host!r} is not a host name or address (an IPv6 address goes in [])"
    return None
