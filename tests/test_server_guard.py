"""The Host / Origin / token guard of the viewer (server/guard.py), with real clients.

The websocket tests open real ``websockets`` client connections to a guarded
viser server on 127.0.0.1; a foreign ``Host`` is sent the way a DNS-rebound
page would (the URL names another host, the socket goes to 127.0.0.1).
"""

from __future__ import annotations

import contextlib
import http.client
import io
import socket

import pytest
import viser
import websockets.asyncio.server as ws_server
from websockets.datastructures import Headers
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from server.guard import AccessPolicy, exposure_warning, guarded_viser_server, is_loopback

SUBPROTOCOL = f"viser-v{viser.__version__}"


# ------------------------------------------------------------------ the rules
@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.0.0.2", True),
        ("localhost", True),
        ("::1", True),
        ("[::1]", True),
        ("0.0.0.0", False),
        ("::", False),
        ("192.168.1.20", False),
        ("myhost.example.org", False),
    ],
)
def test_loopback_and_the_default_token(host, loopback):
    assert is_loopback(host) is loopback
    p = AccessPolicy.create(host)
    assert (p.token is None) is loopback
    assert bool(exposure_warning(host, 8080, p)) is not loopback
    if p.token:
        assert len(p.token) >= 24 and f"?token={p.token}" in exposure_warning(host, 8080, p)[1]


def test_tokens_are_random_and_can_be_switched_off():
    assert AccessPolicy.create("0.0.0.0").token != AccessPolicy.create("0.0.0.0").token
    assert AccessPolicy.create("0.0.0.0", token=False).token is None
    assert (
        "--no-token"
        in exposure_warning("0.0.0.0", 1, AccessPolicy.create("0.0.0.0", token=False))[1]
    )
    assert AccessPolicy.create("127.0.0.1", token="abc").token == "abc"
    with pytest.raises(ValueError):
        AccessPolicy.create("127.0.0.1", token="  ")


@pytest.mark.parametrize("bad", ["evil.example.com", "null", "ftp://x.org", "http://", "x:y"])
def test_allow_origin_must_be_an_http_origin(bad):
    with pytest.raises(ValueError, match="--allow-origin"):
        AccessPolicy.create("127.0.0.1", (bad,))


def _ws(host: str, origin: str | None = None, **extra: str) -> dict[str, str]:
    h = {"Host": host, "Upgrade": "websocket", **extra}
    if origin is not None:
        h["Origin"] = origin
    return h


@pytest.mark.parametrize(
    ("headers", "ok"),
    [
        (_ws("127.0.0.1:8080", "http://127.0.0.1:8080"), True),
        (_ws("localhost:8080", "http://localhost:8080"), True),
        (_ws("[::1]:8080", "http://[::1]:8080"), True),
        (_ws("127.0.0.1:8080"), True),  # no Origin: not a browser
        (_ws("127.0.0.1:8080", "https://proxy.example.org"), True),  # --allow-origin
        (_ws("proxy.example.org", "https://proxy.example.org"), True),
        (_ws("127.0.0.1:8080", "http://evil.example.com"), False),
        (_ws("127.0.0.1:8080", "http://127.0.0.1:9999"), False),  # another local server
        (_ws("127.0.0.1:8080", "null"), False),
        (_ws("evil.example.com:8080", "http://evil.example.com:8080"), False),  # rebinding
        (_ws("127.0.0.1.evil.example.com:8080"), False),
        ({"Upgrade": "websocket"}, False),  # no Host
        ({"Host": "evil.example.com"}, False),  # plain HTTP with a rebound Host
        ({"Host": "127.0.0.1:8080", "Origin": "http://evil.example.com"}, True),  # a GET
    ],
)
def test_host_and_origin_rules(headers, ok):
    p = AccessPolicy.create("127.0.0.1", ("https://proxy.example.org",))
    assert (p.check("/", headers) is None) is ok


def test_a_repeated_host_header_is_refused():
    p = AccessPolicy.create("127.0.0.1")
    h = Headers([("Host", "127.0.0.1"), ("Host", "evil.example.com")])
    assert p.check("/", h) is not None
    assert p.check("/", Headers([("Host", "127.0.0.1")])) is None


def test_wildcard_bind_accepts_ip_literals_and_this_machine_not_other_names():
    p = AccessPolicy.create("0.0.0.0", token="t")
    assert p.check("/?token=t", {"Host": "192.168.7.7:8080"}) is None
    assert p.check("/?token=t", {"Host": f"{socket.gethostname()}:8080"}) is None
    assert p.check("/?token=t", {"Host": "evil.example.com:8080"}) is not None
    assert p.check("/", {"Host": "192.168.7.7:8080"}) is not None  # no token


def test_token_in_query_or_cookie():
    p = AccessPolicy.create("127.0.0.1", token="s3cret")
    h = {"Host": "127.0.0.1:1"}
    assert p.check("/", h) is not None
    assert p.check("/?token=wrong", h) is not None
    assert p.check("/?token=s3cret", h) is None
    assert p.check("/", {**h, "Cookie": f"a=b; {p.cookie_name}=s3cret"}) is None
    assert p.check("/", {**h, "Cookie": f"{p.cookie_name}=s3cre"}) is not None
    assert p.check("/", {**h, "Cookie": "ecmp_viz_token_0000000000=s3cret"}) is not None


# --------------------------------------------------------- real connections
def _start(policy: AccessPolicy) -> viser.ViserServer:
    with contextlib.redirect_stdout(io.StringIO()):
        return guarded_viser_server("127.0.0.1", 0, policy, verbose=False)


@pytest.fixture(scope="module")
def server():
    s = _start(AccessPolicy.create("127.0.0.1", ("https://proxy.example.org",)))
    yield s
    with contextlib.redirect_stdout(io.StringIO()):
        s.stop()


def _open(port: int, url_host: str, origin: str | None, path: str = "", **kw) -> str:
    """Open a websocket to 127.0.0.1:port with ``url_host`` in the URL (its Host header)."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    try:
        with connect(
            f"ws://{url_host}:{port}{path}",
            sock=sock,
            origin=origin,  # type: ignore[arg-type]
            subprotocols=[SUBPROTOCOL],  # type: ignore[list-item]
            open_timeout=10,
            **kw,
        ) as c:
            assert c.subprotocol == SUBPROTOCOL
            return "open"
    except InvalidStatus as e:
        return f"refused {e.response.status_code}"


def test_the_patch_is_scoped_to_the_viser_constructor(server):
    assert ws_server.serve.__name__ == "serve" and isinstance(ws_server.serve, type)


def test_websocket_from_the_own_origin_opens(server):
    port = server.get_port()
    assert _open(port, "127.0.0.1", f"http://127.0.0.1:{port}") == "open"
    assert _open(port, "localhost", f"http://localhost:{port}") == "open"
    assert _open(port, "127.0.0.1", None) == "open"
    assert _open(port, "127.0.0.1", "https://proxy.example.org") == "open"


def test_websocket_from_a_foreign_origin_is_refused(server):
    port = server.get_port()
    assert _open(port, "127.0.0.1", "http://evil.example.com") == "refused 403"
    assert _open(port, "127.0.0.1", f"http://127.0.0.1:{port + 1}") == "refused 403"
    assert _open(port, "127.0.0.1", "null") == "refused 403"


def test_websocket_with_a_rebound_host_is_refused(server):
    port = server.get_port()
    assert _open(port, "evil.example.com", f"http://evil.example.com:{port}") == "refused 403"
    assert _open(port, "evil.example.com", None) == "refused 403"


def _get(port: int, host: str, path: str = "/", headers: dict[str, str] | None = None):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        c.putrequest("GET", path, skip_host=True, skip_accept_encoding=True)
        c.putheader("Host", host)
        for k, v in (headers or {}).items():
            c.putheader(k, v)
        c.endheaders()
        r = c.getresponse()
        return r.status, r.getheader("Set-Cookie"), r.read()
    finally:
        c.close()


def test_http_with_a_rebound_host_is_refused(server):
    port = server.get_port()
    status, _, body = _get(port, f"evil.example.com:{port}")
    assert status == 403 and b"<script" not in body
    status, _, body = _get(port, f"127.0.0.1:{port}")
    assert status == 200 and b"<script" in body  # viser's page is served as before


def test_a_token_server_refuses_everything_without_it():
    s = _start(AccessPolicy.create("127.0.0.1", token="s3cret-token"))
    try:
        port = s.get_port()
        own = f"http://127.0.0.1:{port}"
        assert _get(port, f"127.0.0.1:{port}")[0] == 403
        assert _get(port, f"127.0.0.1:{port}", "/?token=nope")[0] == 403
        assert _open(port, "127.0.0.1", own) == "refused 403"
        assert _open(port, "127.0.0.1", own, "/?token=nope") == "refused 403"
        assert _open(port, "127.0.0.1", own, "/?token=s3cret-token") == "open"
        # the page opened with ?token= gets a cookie; the client's websocket carries it
        status, cookie, _ = _get(port, f"127.0.0.1:{port}", "/?token=s3cret-token")
        assert status == 200 and cookie is not None
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        pair = cookie.split(";")[0]
        assert _get(port, f"127.0.0.1:{port}", "/", {"Cookie": pair})[0] == 200
        assert _open(port, "127.0.0.1", own, additional_headers={"Cookie": pair}) == "open"
        # the token does not excuse a foreign origin
        foreign = "http://evil.example.com"
        assert _open(port, "127.0.0.1", foreign, "/?token=s3cret-token") == "refused 403"
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            s.stop()


def test_serve_refuses_a_bad_allow_origin_with_exit_2(capsys):
    from ecmp_viz.cli import main

    assert main(["serve", "--allow-origin", "evil.example.com", "--port", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--allow-origin" in err[0]
