"""Which ``Host`` names the cockpit answers to: the addresses it is bound to, and their names.

A page from another site can make the browser send requests to the cockpit (DNS rebinding:
its own name made to resolve to 127.0.0.1), but its requests then carry that site's name in
``Host``. So the server answers only a Host that names one of its own addresses:

- bound to one address (``127.0.0.1``, ``192.168.1.5``, ``myhost``): that address, what the
  name resolves to, and the loopback names (``localhost``, ``127.0.0.1``, ``::1``) when it is
  a loopback address;
- bound to every interface (``0.0.0.0``, ``::``): the loopbacks, this machine's host name and
  fully qualified name, every address they resolve to, and the address of each interface a
  route leaves by (IPv4 and IPv6; found by ``connect`` on a UDP socket, which sends nothing).

Any other Host is refused (400).
"""

from __future__ import annotations

import contextlib
import ipaddress
import socket

__all__ = ["WILDCARD_HOSTS", "host_names", "host_of", "origins"]

WILDCARD_HOSTS = frozenset({"0.0.0.0", "::", ""})
_LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
# Documentation addresses (RFC 5737, RFC 3849): a UDP connect to them picks the interface
# of the default route without sending a packet.
_PROBES = ((socket.AF_INET, "192.0.2.1"), (socket.AF_INET6, "2001:db8::1"))


def _resolve(name: str) -> set[str]:
    """The addresses ``name`` resolves to here (none if it does not)."""
    try:
        infos = socket.getaddrinfo(name, None, proto=socket.IPPROTO_TCP)
    except (OSError, UnicodeError):
        return set()
    return {str(info[4][0]).split("%")[0] for info in infos}


def _route_addresses() -> set[str]:
    """The local address of each family's default route (the machine's "own" address)."""
    found: set[str] = set()
    for family, probe in _PROBES:
        with contextlib.suppress(OSError), socket.socket(family, socket.SOCK_DGRAM) as s:
            s.connect((probe, 9))
            found.add(str(s.getsockname()[0]).split("%")[0])
    return found


def _is_loopback(address: str) -> bool:
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


def host_names(bind: str) -> set[str]:
    """The Host names (lower case, IPv6 without brackets) a server bound to ``bind`` answers.

    Parameters
    ----------
    bind : the address or name given to ``--host``; ``0.0.0.0`` or ``::`` mean every interface
    """
    bind = bind.strip().strip("[]").lower()
    if bind in WILDCARD_HOSTS:
        names = {socket.gethostname(), socket.getfqdn()}
        addresses = _route_addresses()
        for name in list(names):
            addresses |= _resolve(name)
        names |= addresses | _LOOPBACK_NAMES | {"0.0.0.0", "::"}
        if bind == "0.0.0.0":  # an IPv4 socket: no IPv6 address reaches it
            names = {n for n in names if ":" not in n}
    else:
        addresses = _resolve(bind) or {bind}
        names = {bind} | addresses
        if any(_is_loopback(a) for a in addresses):
            names.add("localhost")
        for own in {socket.gethostname(), socket.getfqdn()}:
            if _resolve(own) & addresses - {"127.0.0.1", "::1"}:
                names.add(own)  # the machine's name, where it resolves to the bound address
    return {n.lower() for n in names if n}


def host_of(header: str) -> str:
    """The name in a ``Host`` header (``name``, ``name:port``, ``[v6]:port``), lower case."""
    header = header.strip().lower()
    if header.startswith("["):
        return header[1:].split("]", 1)[0]
    if header.count(":") > 1:  # a bare IPv6 address (no port can be told apart)
        return header
    return header.split(":", 1)[0]


def origins(names: set[str], port: int) -> set[str]:
    """The ``Origin`` values of pages served by this server under each of ``names``."""
    out: set[str] = set()
    for name in names:
        shown = f"[{name}]" if ":" in name else name
        out.add(f"http://{shown}:{port}")
        if port == 80:
            out.add(f"http://{shown}")
    return out
