"""Who may talk to the service and the viewer from a browser: the one origin rule of both ports.

A browser sends `Host` (the name it used to reach us) with every request and `Origin` (the page
that made it) with cross-origin ones and every websocket. Two attacks hide there:

* DNS rebinding: a hostile name resolving to 127.0.0.1 reaches the port with `Host: evil.example`;
  a request whose host is not one of ours is refused (both ports, every method).
* Cross-site requests and websocket hijacking: a page open in the operator's browser posts to, or
  opens a websocket on, the service; a state-changing request or a websocket whose `Origin` is
  not ours is refused, token or not.

Ours: the loopback names (127.0.0.1, localhost, ::1), the address the service binds when it is
not a wildcard, and `VOXPLORE_ALLOWED_HOSTS`; an origin is ours when its host is ours and its port
is the service's or the viewer's, or when it is listed in `VOXPLORE_CORS_ORIGINS`. Requests
without `Origin` (scripts, curl) pass the origin rule: they cannot ride on a browser's session.
"""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import urlsplit

LOOPBACK_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})
WILDCARD_HOSTS = frozenset({"", "0.0.0.0", "::"})


@dataclass(frozen=True)
class OriginPolicy:
    """The host names and origins the service answers.

    Attributes:
        hosts: host names (lower case, IPv6 without brackets) a request may name in `Host`.
        ports: the ports of our pages (service and viewer); 0 = any port of an allowed host.
        origins: further origins allowed as they are (scheme://host:port, lower case).
    """

    hosts: frozenset[str]
    ports: frozenset[int]
    origins: frozenset[str] = frozenset()

    @classmethod
    def of(
        cls,
        bind_host: str,
        ports: tuple[int, ...],
        extra_hosts: tuple[str, ...] = (),
        extra_origins: tuple[str, ...] = (),
    ) -> OriginPolicy:
        """The policy of a service bound to `bind_host` serving pages on `ports`."""
        hosts = set(LOOPBACK_HOSTS) | {_bare(host) for host in extra_hosts}
        if bind_host not in WILDCARD_HOSTS:
            hosts.add(_bare(bind_host))
        return cls(
            frozenset(hosts),
            frozenset(ports),
            frozenset(origin.rstrip("/").lower() for origin in extra_origins),
        )

    def host_allowed(self, host_header: str | None) -> bool:
        """Whether a request's `Host` header names us (an absent header is HTTP/1.0: allowed)."""
        if host_header is None:
            return True
        host, _ = _split_host_port(host_header)
        return host is not None and host in self.hosts

    def origin_allowed(self, origin_header: str | None) -> bool:
        """Whether a request's `Origin` is one of our pages (no header: not a browser page)."""
        if origin_header is None:
            return True
        origin = origin_header.strip().rstrip("/").lower()
        if origin in self.origins:
            return True
        try:
            parts = urlsplit(origin)
            port = parts.port
        except ValueError:
            return False
        if parts.scheme not in ("http", "https") or parts.hostname is None:
            return False  # "null" (sandboxed frames, files) and other schemes
        if port is None:
            port = 443 if parts.scheme == "https" else 80
        return parts.hostname in self.hosts and (port in self.ports or 0 in self.ports)


def _bare(host: str) -> str:
    return host.strip().strip("[]").lower()


def _split_host_port(value: str) -> tuple[str | None, int | None]:
    """(host, port) of a `Host` header value; (None, None) if it is malformed."""
    try:
        parts = urlsplit(f"//{value.strip()}")
        return (parts.hostname, parts.port)
    except ValueError:
        return (None, None)
