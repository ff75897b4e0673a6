"""Who may open the viewer: a Host and Origin check on every request, a token off loopback.

A web page open in the user's browser can open a websocket to
``127.0.0.1:8080`` (browsers do not apply the same-origin policy to
websockets) and press every button; DNS rebinding even lets it read the page.
:class:`AccessPolicy` refuses, with HTTP 403:

* a ``Host`` header that is not a name of this server (loopback names, the
  bound address, on a wildcard bind also this machine's name and any IP
  literal): a rebound attacker's domain is refused;
* a websocket upgrade whose ``Origin`` is not the page's own
  (``http(s)://<Host>``) nor in ``allowed_origins`` (``--allow-origin``);
  clients that send no Origin (not a browser) pass this check;
* when a token is set (by default on any non-loopback bind, as Jupyter does)
  every request without it, in the query (``?token=``) or in the cookie set
  when the page was opened with it (viser's client drops the query from its
  websocket URL, so the cookie carries it).

viser 1.1.1 offers no hook for this: its ``WebsockServer`` calls
``websockets.asyncio.server.serve(..., process_request=viser_http_server)``
inside its server thread. :func:`guarded_viser_server` replaces that one
module attribute while the ``ViserServer`` is constructed (the constructor
returns only after the thread called ``serve``) with a wrapper that puts
:meth:`AccessPolicy.check` in front of viser's own ``process_request``, and
fails loudly if viser did not call it (a changed viser must not silently run
unguarded). The upstream fix would be a ``process_request`` / allowed-origins
option of ``ViserServer``.
"""

from __future__ import annotations

import hmac
import http
import inspect
import ipaddress
import secrets
import socket
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from hashlib import sha256
from http.cookies import CookieError, SimpleCookie
from typing import Any
from urllib.parse import parse_qs, urlsplit

import viser

_WILDCARDS = ("", "0.0.0.0", "::", "[::]")
_LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
_PATCH_LOCK = threading.Lock()


def is_loopback(host: str) -> bool:
    """Whether binding ``host`` keeps the server on this machine (other names: no)."""
    h = host.strip().strip("[]").lower()
    if h == "localhost":
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def _host_name(header: str) -> str:
    """The host part of a ``Host`` header or an origin's netloc, lowercase, no port."""
    h = header.strip().lower()
    if h.startswith("["):
        return h[1 : h.find("]")] if "]" in h else h
    return h.rsplit(":", 1)[0] if h.count(":") == 1 else h


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def _norm_origin(origin: str) -> str:
    o = origin.strip().lower().rstrip("/")
    parts = urlsplit(o)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise ValueError(f"--allow-origin: {origin!r} is not an origin like https://host:port")
    return f"{parts.scheme}://{parts.netloc}"


@dataclass(frozen=True)
class AccessPolicy:
    """The Host / Origin / token rules of one server.

    Attributes:
        bind_host: the address the server binds.
        allowed_origins: further origins allowed to open the websocket
            (``scheme://host[:port]``); their hosts are allowed Host names.
        token: the secret every request must carry (None: no token).
    """

    bind_host: str
    allowed_origins: tuple[str, ...] = ()
    token: str | None = None

    @classmethod
    def create(
        cls, bind_host: str, allowed_origins: tuple[str, ...] = (), token: str | bool = "auto"
    ) -> AccessPolicy:
        """A policy; ``token="auto"``: a random one iff ``bind_host`` is not loopback.

        ``token`` may also be False / None (none) or True (a random one) or the token itself.

        Raises:
            ValueError: an allowed origin is not ``http(s)://host[:port]``, or the token is empty.
        """
        origins = tuple(_norm_origin(o) for o in allowed_origins)
        if token == "auto":
            token = not is_loopback(bind_host)
        if token is True:
            tok: str | None = secrets.token_urlsafe(24)
        elif token is False or token is None:
            tok = None
        elif isinstance(token, str) and token.strip():
            tok = token.strip()
        else:
            raise ValueError("the access token must be a non-empty string")
        return cls(bind_host=bind_host, allowed_origins=origins, token=tok)

    # ------------------------------------------------------------- names
    @property
    def cookie_name(self) -> str:
        """Name of the cookie carrying the token (per token: servers on one host do not clash)."""
        digest = sha256((self.token or "").encode()).hexdigest()[:10]
        return f"ecmp_viz_token_{digest}"

    def host_allowed(self, host_header: str | None) -> bool:
        """Whether a ``Host`` header names this server."""
        if not host_header:
            return False
        name = _host_name(host_header)
        bound = _host_name(self.bind_host) if self.bind_host not in _WILDCARDS else ""
        if name in _LOOPBACK_NAMES or name == bound:
            return True
        if any(name == _host_name(urlsplit(o).netloc) for o in self.allowed_origins):
            return True
        if self.bind_host in _WILDCARDS:  # every interface: its addresses and this machine's name
            return _is_ip(name) or name == socket.gethostname().lower()
        return False

    def origin_allowed(self, origin: str | None, host_header: str) -> bool:
        """Whether a websocket from ``origin`` may connect (no Origin: not a browser, allowed)."""
        if origin is None:
            return True
        try:
            o = _norm_origin(origin)
        except ValueError:  # "null" (sandboxed frames, file://) and garbage
            return False
        own = {f"http://{host_header.strip().lower()}", f"https://{host_header.strip().lower()}"}
        return o in own or o in self.allowed_origins

    def token_of(self, path: str, headers: Mapping[str, str]) -> tuple[bool, bool]:
        """(the request carries the token, it came in the query string)."""
        if self.token is None:
            return True, False
        for t in parse_qs(urlsplit(path).query).get("token", []):
            if hmac.compare_digest(t.encode(), self.token.encode()):
                return True, True
        raw = _single(headers, "Cookie")
        if raw:
            try:
                jar = SimpleCookie(raw)
            except CookieError:
                return False, False
            c = jar.get(self.cookie_name)
            if c is not None and hmac.compare_digest(c.value.encode(), self.token.encode()):
                return True, False
        return False, False

    def check(self, path: str, headers: Any) -> tuple[http.HTTPStatus, str] | None:
        """Why a request must be refused (status, one line), or None to let it through.

        Args:
            path: the request target (with its query string).
            headers: its headers (``.get(name)``; a ``websockets`` Headers or a dict).
        """
        host = _single(headers, "Host")
        if host is None or not self.host_allowed(host):
            return http.HTTPStatus.FORBIDDEN, f"Host {host!r} is not a name of this server"
        if not self.token_of(path, headers)[0]:
            return (
                http.HTTPStatus.FORBIDDEN,
                "this server needs its access token: open the URL (with ?token=) it printed",
            )
        if (_single(headers, "Upgrade") or "").lower() == "websocket":
            origin = _single(headers, "Origin")
            if not self.origin_allowed(origin, host):
                return http.HTTPStatus.FORBIDDEN, f"websocket from origin {origin!r} refused"
        return None

    def url(self, host: str, port: int) -> str:
        """The URL to open (with the token when there is one)."""
        h = f"[{host}]" if ":" in host and not host.startswith("[") else host
        return f"http://{h}:{port}" + (f"/?token={self.token}" if self.token else "")


def _single(headers: Any, name: str) -> str | None:
    """One header value; None when absent, and when repeated (a repeated Host is refused)."""
    get_all = getattr(headers, "get_all", None)
    if get_all is not None:
        vals = get_all(name)
        return vals[0] if len(vals) == 1 else None
    return headers.get(name)


#: ``routes(path)`` of :func:`guarded_viser_server`: (body, content type) or None (viser's).
Routes = Callable[[str], "tuple[bytes, str] | None"]


def guard_process_request(
    policy: AccessPolicy,
    inner: Callable[[Any, Any], Any] | None,
    routes: Routes | None = None,
    bridge: Any = None,
) -> Callable[[Any, Any], Any]:
    """A ``websockets`` ``process_request`` running ``policy.check`` before ``routes``
    (the app's own files, see :mod:`server.files`) and ``inner`` (viser's).

    ``bridge`` (a :class:`server.bridge.ClientBridge`) answers its own paths after the
    check and adds its script tag to the page (index.html).
    """

    def add_cookie(request: Any, response: Any) -> Any:
        if response is not None and policy.token and policy.token_of(request.path, {})[1]:
            response.headers["Set-Cookie"] = (
                f"{policy.cookie_name}={policy.token}; Path=/; HttpOnly; SameSite=Strict"
            )
        return response

    def process_request(connection: Any, request: Any) -> Any:
        refusal = policy.check(request.path, request.headers)
        if refusal is not None:
            return connection.respond(refusal[0], refusal[1] + "\n")
        plain = request.headers.get("Upgrade") != "websocket"
        if bridge is not None and plain:
            mine = bridge.handle(request.path)
            if mine is not None:
                return add_cookie(request, mine)
        own = None
        if routes is not None and plain:
            own = routes(request.path)
            if own is not None and bridge is not None:
                own = (bridge.rewrite_body(request.path, own[0]), own[1])
        if own is not None:
            from websockets.datastructures import Headers
            from websockets.http11 import Response

            body, ctype = own
            headers = Headers([("Content-Type", ctype), ("Content-Length", str(len(body)))])
            headers["Cache-Control"] = "no-store"
            return add_cookie(request, Response(200, "OK", headers, body))
        response: Any = None if inner is None else inner(connection, request)
        if inspect.isawaitable(response):

            async def later() -> Any:
                r = await response
                return add_cookie(request, r if bridge is None else bridge.rewrite(request.path, r))

            return later()
        if bridge is not None:
            response = bridge.rewrite(request.path, response)
        return add_cookie(request, response)

    return process_request


@contextmanager
def _serve_wrapped(
    policy: AccessPolicy, routes: Routes | None = None, bridge: Any = None
) -> Iterator[list[int]]:
    """Route every ``websockets.asyncio.server.serve`` call in this block through the guard."""
    import websockets.asyncio.server as ws_server

    original = ws_server.serve
    calls: list[int] = []

    def serve(*args: Any, **kwargs: Any) -> Any:
        kwargs["process_request"] = guard_process_request(
            policy, kwargs.get("process_request"), routes, bridge
        )
        calls.append(1)
        return original(*args, **kwargs)

    with _PATCH_LOCK:
        ws_server.serve = serve  # type: ignore[misc,assignment]
        try:
            yield calls
        finally:
            ws_server.serve = original  # type: ignore[misc]


def guarded_viser_server(
    host: str,
    port: int,
    policy: AccessPolicy,
    routes: Routes | None = None,
    bridge: Any = None,
    **kw: Any,
) -> viser.ViserServer:
    """A ``viser.ViserServer`` whose HTTP and websocket handshakes pass ``policy`` first.

    ``routes`` answers the app's own paths (after the check; see :mod:`server.files`);
    ``bridge`` (:class:`server.bridge.ClientBridge`) our page script and its commands.

    Raises:
        RuntimeError: viser started its server some other way (the guard would be missing).
    """
    with _serve_wrapped(policy, routes, bridge) as calls:
        server = viser.ViserServer(host=host, port=port, **kw)
    if not calls:
        server.stop()
        raise RuntimeError(
            f"viser {viser.__version__} did not start its server through "
            "websockets.asyncio.server.serve: the Host/Origin guard cannot be installed"
        )
    return server


def exposure_warning(host: str, port: int, policy: AccessPolicy) -> list[str]:
    """What ``serve`` tells the user about a non-loopback bind (nothing on loopback)."""
    if is_loopback(host):
        return []
    who = "every interface" if host in _WILDCARDS else host
    lines = [f"serving on {who}: other machines can reach this viewer"]
    if policy.token:
        name = socket.gethostname() if host in _WILDCARDS else host
        lines.append(f"open {policy.url(name, port)} (the token is required)")
    else:
        lines.append("--no-token: anyone who can reach the port can drive the viewer")
    return lines
