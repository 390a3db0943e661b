"""Limits on a request's head (request line and headers) for `fleetcast serve`.

uvicorn's httptools protocol buffers a request's headers without bound: one 64 MB header cost the API
7 s and 125 MiB before any route ran. This protocol counts the bytes and lines of each request's head
as they arrive and answers 431 (closing the connection) once either passes its limit, before the
parser has buffered more. Bodies are not counted: their limits are the routes' (api/body_limit.py).
"""

from __future__ import annotations

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

MAX_HEAD_BYTES = 64 * 1024  # the request line and every header, together
MAX_HEAD_LINES = 101  # the request line and at most 100 headers


class BoundedHttpToolsProtocol(HttpToolsProtocol):
    def __init__(self, *args, **kwargs) -> None:  # noqa: ANN002, ANN003 - uvicorn's own signature
        super().__init__(*args, **kwargs)
        self._in_head, self._head_bytes, self._head_lines = True, 0, 0

    def data_received(self, data: bytes) -> None:
        if self._in_head:
            self._head_bytes += len(data)
            self._head_lines += data.count(b"\n")
            # The blank line that ends the head is one more line than its headers.
            if self._head_bytes > MAX_HEAD_BYTES or self._head_lines > MAX_HEAD_LINES + 1:
                self._refuse()
                return
        super().data_received(data)

    def on_headers_complete(self) -> None:
        self._in_head = False
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        super().on_message_complete()
        self._in_head, self._head_bytes, self._head_lines = True, 0, 0

    def _refuse(self) -> None:
        msg = (f"request head too large: at most {MAX_HEAD_BYTES} bytes and {MAX_HEAD_LINES - 1} headers").encode()
        self.transport.write(b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-type: text/plain; "
                             b"charset=utf-8\r\ncontent-length: " + str(len(msg)).encode() + b"\r\nconnection: close"
                             b"\r\n\r\n" + msg)
        self.transport.close()
