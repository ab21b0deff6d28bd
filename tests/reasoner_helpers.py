"""Helpers of the reasoner tests: a reasoner that trial-runs in a sandbox (the `sandbox` fixture of the
reasoner tests is in conftest.py), a loopback chat server."""

from __future__ import annotations

import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from reasoner import Reasoner, Sandbox
from tools.registry import Registry

REGISTRY = Registry.discover()


def reasoner(sandbox: Sandbox, llm=None, cache=None, **kw) -> Reasoner:
    """A reasoner over the discovered tools whose checker is a trial run in `sandbox`."""
    return Reasoner(REGISTRY, llm, cache, checker=lambda p, q: sandbox.trial(p, q).error, **kw)


class LoopbackChatServer:
    """An HTTP server on 127.0.0.1 in a thread; `answer(request_bytes)` gives each POST's (status, headers, body)."""

    def __init__(self) -> None:
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a) -> None:
                pass

            def do_POST(self) -> None:
                n = int(self.headers["Content-Length"])
                self.rfile.read(n)
                status, headers, data = outer.answer(n)
                self.send_response(status)
                for name, value in {"Content-Type": "application/json", **headers}.items():
                    self.send_header(name, value)
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def answer(self, request_bytes: int) -> tuple[int, dict[str, str], bytes]:
        raise NotImplementedError

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
