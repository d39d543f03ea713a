"""A small fault-injecting reverse proxy for tests: client -> proxy (127.0.0.1) -> a real S3 endpoint.

For a share of requests it answers 500 or 503 (S3-style XML errors), resets the connection (RST), or sends the
headers of the full object and then cuts the body short. Decisions are deterministic: each one is drawn from
``Random(f"{seed}:{method}:{path}:{n}")`` where ``n`` counts earlier requests for the same method and path, so
thread scheduling does not change which attempt fails. Bounded: at most ``max_faults_per_path`` faults for one
path (a retry eventually gets through) and ``max_faults`` in all. Every request is recorded, so tests can count
GETs. It stops by itself after ``lifetime`` seconds.
"""

from __future__ import annotations

import http.client
import random
import socket
import struct
import threading
import time
from collections import Counter
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import urlsplit

FAULT_KINDS = ("500", "503", "reset", "short")
_HOP_BY_HOP = {"connection", "keep-alive", "proxy-connection", "transfer-encoding", "te", "trailer", "upgrade", "host"}
_ERRORS = {"500": ("InternalError", "We encountered an internal error. Please try again."),
           "503": ("ServiceUnavailable", "Please reduce your request rate.")}


class FaultProxy:
    def __init__(
        self, upstream: str, *, seed: int = 0, rate: float = 0.0, kinds=FAULT_KINDS, max_faults_per_path: int = 2,
        max_faults: int | None = None, delay: float = 0.0, lifetime: float = 300.0, objects_only: bool = False,
    ):
        up = urlsplit(upstream)
        self.upstream = (up.hostname, up.port or 80)
        self.seed, self.rate, self.kinds = seed, rate, tuple(kinds)
        self.max_faults_per_path, self.max_faults = max_faults_per_path, max_faults
        self.delay, self.lifetime, self.objects_only = delay, lifetime, objects_only
        self.requests: list[tuple[str, str]] = []  # (method, path with query), in arrival order
        self.faults: list[tuple[str, str, str]] = []  # (kind, method, path)
        self._seen: Counter = Counter()
        self._faulted: Counter = Counter()
        self._lock = threading.Lock()
        self._server: ThreadingHTTPServer | None = None
        self._timer: threading.Timer | None = None

    # ------------------------------------------------------------------ lifecycle
    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self._server.server_address[1]}"

    def start(self) -> FaultProxy:
        proxy = self

        class Handler(_Handler):
            owner = proxy

        self._server = _QuietServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        threading.Thread(target=self._server.serve_forever, daemon=True).start()
        self._timer = threading.Timer(self.lifetime, self.stop)
        self._timer.daemon = True
        self._timer.start()
        return self

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        if self._server is not None:
            server, self._server = self._server, None
            threading.Thread(target=server.shutdown, daemon=True).start()  # safe from the timer thread too
            server.server_close()

    def __enter__(self) -> FaultProxy:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------------ records
    def object_gets(self) -> Counter:
        """Path (without query) -> number of GETs of an object (listings, which carry a query, excluded)."""
        with self._lock:
            return Counter(p for m, p in self.requests if m == "GET" and "?" not in p)

    def decide(self, method: str, path: str) -> str | None:
        with self._lock:
            self.requests.append((method, path))
            n = self._seen[(method, path)]
            self._seen[(method, path)] += 1
            if self.rate <= 0 or (self.objects_only and (method != "GET" or "?" in path)):
                return None
            if self._faulted[path] >= self.max_faults_per_path:
                return None
            if self.max_faults is not None and len(self.faults) >= self.max_faults:
                return None
            rng = random.Random(f"{self.seed}:{method}:{path}:{n}")
            if rng.random() >= self.rate:
                return None
            kind = rng.choice(self.kinds)
            if kind == "short" and method != "GET":
                kind = "500"
            self._faulted[path] += 1
            self.faults.append((kind, method, path))
            return kind


class _QuietServer(ThreadingHTTPServer):
    def handle_error(self, request, client_address) -> None:  # injected resets make broken pipes: expected
        pass


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    owner: FaultProxy

    def log_message(self, *args) -> None:  # quiet
        pass

    def _handle(self) -> None:
        body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
        kind = self.owner.decide(self.command, self.path)
        if self.owner.delay:
            time.sleep(self.owner.delay)
        if kind in _ERRORS:
            return self._s3_error(int(kind), *_ERRORS[kind])
        if kind == "reset":
            return self._reset()
        status, headers, data = self._forward(body)
        if kind == "short" and len(data) > 1:
            self.send_response(status)
            for k, v in headers:
                self.send_header(k, v)
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data[: len(data) // 2])
            self.wfile.flush()
            return self._reset()
        self.send_response(status)
        for k, v in headers:
            self.send_header(k, v)
        if self.command == "HEAD":
            self.end_headers()
            return None
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)
        return None

    do_GET = do_PUT = do_POST = do_DELETE = do_HEAD = _handle

    def _forward(self, body: bytes) -> tuple[int, list[tuple[str, str]], bytes]:
        conn = http.client.HTTPConnection(*self.owner.upstream, timeout=60)
        try:
            headers = {k: v for k, v in self.headers.items() if k.lower() not in _HOP_BY_HOP}
            headers["Host"] = f"{self.owner.upstream[0]}:{self.owner.upstream[1]}"
            conn.request(self.command, self.path, body=body or None, headers=headers)
            resp = conn.getresponse()
            data = resp.read()
            keep = [(k, v) for k, v in resp.getheaders() if k.lower() not in _HOP_BY_HOP | {"content-length"}]
            if self.command == "HEAD":
                keep.append(("Content-Length", resp.getheader("Content-Length", "0")))
            return resp.status, keep, data
        finally:
            conn.close()

    def _s3_error(self, status: int, code: str, message: str) -> None:
        data = (f'<?xml version="1.0" encoding="UTF-8"?>\n<Error><Code>{code}</Code><Message>{message}</Message>'
                f"<RequestId>faultproxy</RequestId></Error>").encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/xml")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def _reset(self) -> None:
        """Closes with SO_LINGER 0: the client sees a connection reset, not a clean end."""
        self.close_connection = True
        try:
            self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            self.connection.close()
        except OSError:
            pass
