"""Keyboard and pointer events from the page to the server, over our own origin.

viser 1.1.1's client is a prebuilt bundle with no keyboard or plot-click
events for the server. :class:`ClientBridge` adds them without touching the
bundle:

* viser's ``index.html`` is served with one extra tag,
  ``<script src="/ecmp/client.js">`` (:data:`SCRIPT_PATH`, our file
  ``server/client_js/client.js``; same origin, no CDN);
* when a tab connects, the server sends it (viser's ``RunJavascriptMessage``,
  to that tab only) its client id and a random per-tab secret;
* the script turns key presses, clicks / drags on the plots and the phase
  bar and wheel zooms into ``GET /ecmp/cmd?c=<id>&s=<secret>&k=<kind>&a=<arg>``
  requests, which pass :class:`server.guard.AccessPolicy` (Host, token) like
  every other request, and then the secret check: a page of another origin
  can neither read the secret nor guess it.

Commands reach the handler registered with :meth:`ClientBridge.on`, with the
tab's client id, in one worker thread (never in the websocket event loop).
Arguments are short strings parsed by the handler; nothing is evaluated.
"""

from __future__ import annotations

import gzip
import http
import json
import logging
import secrets
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import viser
from viser import _messages
from websockets.datastructures import Headers
from websockets.http11 import Response

_log = logging.getLogger(__name__)

SCRIPT_PATH = "/ecmp/client.js"
CMD_PATH = "/ecmp/cmd"
_JS_FILE = Path(__file__).resolve().parent / "client_js" / "client.js"
#: Longest accepted argument of a command (characters).
MAX_ARG = 64

Handler = Callable[[int, str], object]


def _response(status: http.HTTPStatus, body: bytes, ctype: str) -> Response:
    headers = Headers(
        {
            "Content-Type": ctype,
            "Content-Length": str(len(body)),
            "Cache-Control": "no-store",
            "X-Content-Type-Options": "nosniff",
        }
    )
    return Response(status.value, status.phrase, headers, body)


def inject_script(html: bytes) -> bytes:
    """viser's index.html with our script tag first in ``<head>`` (unchanged without one)."""
    tag = f'<script src="{SCRIPT_PATH}"></script>'.encode()
    i = html.find(b"<head>")
    if i < 0:
        return html
    j = i + len(b"<head>")
    return html[:j] + tag + html[j:]


class ClientBridge:
    """Per-tab secrets, the script and the command endpoint (see the module docstring)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._secrets: dict[int, str] = {}
        self._handlers: dict[str, Handler] = {}
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="ecmp-bridge")
        self._script = _JS_FILE.read_bytes()
        #: Commands handled so far (for tests).
        self.handled = 0

    # ------------------------------------------------------------ handlers
    def on(self, kind: str, handler: Handler) -> None:
        """Call ``handler(client_id, arg)`` for commands of ``kind``."""
        self._handlers[kind] = handler

    def attach(self, server: viser.ViserServer) -> None:
        """Send each connecting tab its id and secret."""

        def connect(client: viser.ClientHandle) -> None:
            secret = secrets.token_urlsafe(18)
            with self._lock:
                self._secrets[client.client_id] = secret
            payload = json.dumps({"c": client.client_id, "s": secret})
            src = f"window.__ecmpSession = {payload}; window.__ecmpReady && window.__ecmpReady();"
            client._websock_connection.queue_message(  # noqa: SLF001 - no public per-tab JS call
                _messages.RunJavascriptMessage(source=src)
            )

        def disconnect(client: viser.ClientHandle) -> None:
            with self._lock:
                self._secrets.pop(client.client_id, None)

        server.on_client_connect(connect)
        server.on_client_disconnect(disconnect)

    def stop(self) -> None:
        """Stop the worker thread."""
        self._pool.shutdown(wait=False, cancel_futures=True)

    # ---------------------------------------------------------------- HTTP
    def handle(self, path: str) -> Response | None:
        """Our response to a request for ``path`` (None: not ours, viser serves it)."""
        parts = urlsplit(path)
        if parts.path == SCRIPT_PATH:
            return _response(http.HTTPStatus.OK, self._script, "application/javascript")
        if parts.path != CMD_PATH:
            return None
        q = {k: v[0] for k, v in parse_qs(parts.query).items() if v}
        try:
            cid = int(q.get("c", ""))
        except ValueError:
            return _response(http.HTTPStatus.BAD_REQUEST, b"bad client id\n", "text/plain")
        with self._lock:
            secret = self._secrets.get(cid)
        given = q.get("s", "")
        if secret is None or not secrets.compare_digest(given.encode(), secret.encode()):
            return _response(http.HTTPStatus.FORBIDDEN, b"unknown tab\n", "text/plain")
        kind, arg = q.get("k", ""), q.get("a", "")
        handler = self._handlers.get(kind)
        if handler is None or len(arg) > MAX_ARG:
            return _response(http.HTTPStatus.BAD_REQUEST, b"unknown command\n", "text/plain")
        self._pool.submit(self._run, handler, cid, kind, arg)
        return _response(http.HTTPStatus.NO_CONTENT, b"", "text/plain")

    def _run(self, handler: Handler, cid: int, kind: str, arg: str) -> None:
        try:
            handler(cid, arg)
        except (ValueError, KeyError, IndexError) as exc:  # a bad argument: log, go on
            _log.warning("command %s(%r) of tab %d refused: %s", kind, arg, cid, exc)
        finally:
            self.handled += 1

    def rewrite_body(self, path: str, body: bytes) -> bytes:
        """The body of an app-served page with the script tag (only ``/`` and index.html)."""
        if urlsplit(path).path not in ("/", "/index.html"):
            return body
        return inject_script(body)

    def rewrite(self, path: str, response: Any) -> Any:
        """Put the script tag into viser's index.html responses (others unchanged)."""
        p = urlsplit(path).path
        if response is None or p not in ("/", "/index.html"):
            return response
        if getattr(response, "status_code", 0) != 200:
            return response
        body = response.body
        if response.headers.get("Content-Encoding") == "gzip":
            body = gzip.decompress(body)
        return _response(http.HTTPStatus.OK, inject_script(body), "text/html; charset=utf-8")
