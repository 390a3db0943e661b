"""Limits on a request's head (request line and headers) for `fleetcast serve`.

uvicorn's httptools protocol buffers a request's headers without bound: one 64 MB header cost the API
7 s and 125 MiB before any route ran. This protocol answers 431 and closes the connection when a head
passes MAX_HEAD_BYTES or MAX_HEADERS:
- while the head is incomplete, by the bytes read so far (a header still arriving is buffered by the
  parser, which calls no callback until it ends): at most one read (256 KiB) past the limit is held;
- as each header is parsed, by their count and size, so a head that arrives in one read is judged too.
Bodies are not counted: their limits are the routes' (api/body_limit.py).
"""

from __future__ import annotations

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

MAX_HEAD_BYTES = 64 * 1024  # the request line and every header, together
MAX_HEADERS = 100


class _HeadTooLarge(Exception):
    pass


class BoundedHttpToolsProtocol(HttpToolsProtocol):
    def __init__(self, *args, **kwargs) -> None:  # noqa: ANN002, ANN003 - uvicorn's own signature
        super().__init__(*args, **kwargs)
        self._refused = False
        self._new_head()

    def _new_head(self) -> None:
        self._in_head, self._read_bytes, self._headers, self._header_bytes = True, 0, 0, 0

    def data_received(self, data: bytes) -> None:
        if self._refused:
            return
        if self._in_head:
            self._read_bytes += len(data)
        super().data_received(data)
        # One read may hold the end of the head and the start of the body: only a head still
        # incomplete after this read is judged by bytes read, so a body never counts against it.
        if self._in_head and not self._refused and self._read_bytes > MAX_HEAD_BYTES:
            self._refuse()

    def on_url(self, url: bytes) -> None:
        self._header_bytes += len(url)
        super().on_url(url)

    def on_header(self, name: bytes, value: bytes) -> None:
        self._headers += 1
        self._header_bytes += len(name) + len(value) + 4  # ": " and CRLF
        if self._headers > MAX_HEADERS or self._header_bytes > MAX_HEAD_BYTES:
            self._refuse()
            raise _HeadTooLarge  # stops the parser; uvicorn's answer to it is suppressed below
        super().on_header(name, value)

    def on_headers_complete(self) -> None:
        self._in_head = False
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        super().on_message_complete()
        self._new_head()

    def send_400_response(self, msg: str) -> None:
        if not self._refused:  # the parser error this protocol raised: the 431 is already sent
            super().send_400_response(msg)

    def _refuse(self) -> None:
        self._refused = True
        msg = f"request head too large: at most {MAX_HEAD_BYTES} bytes and {MAX_HEADERS} headers".encode()
        self.transport.write(b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-type: text/plain; "
                             b"charset=utf-8\r\ncontent-length: " + str(len(msg)).encode() + b"\r\nconnection: close"
                             b"\r\n\r\n" + msg)
        self.transport.close()
