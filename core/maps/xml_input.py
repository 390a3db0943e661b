"""Reading untrusted XML map uploads: bounded gzip decompression and parse errors as MapImportError.

ElementTree never fetches external entities or DTDs, and the expat it runs on (>= 2.4.1, checked in the
tests) refuses entity-expansion bombs, so no extra XML dependency is needed. What expat cannot bound is
a gzip bomb, hence the cap on decompressed size.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zlib

from core.errors import MapImportError
from core.maps.limits import MAX_DECOMPRESSED_BYTES, MAX_XML_ELEMENTS

GZIP_MAGIC = b"\x1f\x8b"


def gunzip_bounded(data: bytes, limit: int = MAX_DECOMPRESSED_BYTES) -> bytes:
    """Decompress every gzip member of `data`, refusing output larger than `limit` bytes."""
    out = bytearray()
    rest = data
    while rest:
        inflater = zlib.decompressobj(wbits=16 + zlib.MAX_WBITS)
        try:
            out += inflater.decompress(rest, limit + 1 - len(out))
        except zlib.error as exc:
            raise MapImportError("gzip data is corrupt", reason=str(exc)) from exc
        if len(out) > limit:
            raise MapImportError("decompressed map is larger than the limit", limit_bytes=limit)
        if not inflater.eof:
            raise MapImportError("gzip data is truncated", compressed_bytes=len(data))
        rest = inflater.unused_data
    return bytes(out)


def gunzip_head(data: bytes, size: int = 64 * 1024) -> bytes:
    """The first `size` decompressed bytes, enough to find the root element."""
    try:
        return zlib.decompressobj(wbits=16 + zlib.MAX_WBITS).decompress(data, size)
    except zlib.error as exc:
        raise MapImportError("gzip data is corrupt", reason=str(exc)) from exc


def local_name(tag: str) -> str:
    """Element name without an XML namespace."""
    return tag.rsplit("}", 1)[-1]


class _TooManyElements(Exception):
    pass


class _CountingTreeBuilder(ET.TreeBuilder):
    """Builds the tree as ElementTree does, refusing the element past `limit` before it is built: a
    document of millions of empty elements is a few MB but would take gigabytes as a tree."""

    def __init__(self, limit: int) -> None:
        super().__init__()
        self.count, self.limit = 0, limit

    def start(self, tag: str, attrs: dict[str, str]) -> ET.Element:
        self.count += 1
        if self.count > self.limit:
            raise _TooManyElements
        return super().start(tag, attrs)


def parse_xml(data: bytes, fmt: str, max_elements: int = MAX_XML_ELEMENTS) -> ET.Element:
    parser = ET.XMLParser(target=_CountingTreeBuilder(max_elements))
    try:
        parser.feed(data)
        return parser.close()
    except _TooManyElements:
        raise MapImportError(f"{fmt} map has more XML elements than the limit", limit=max_elements) from None
    except ET.ParseError as exc:
        line, column = exc.position
        raise MapImportError(f"{fmt} map is not well-formed XML", line=line, column=column) from exc


def root_element_name(head: bytes) -> str | None:
    """Name of the first element in a (possibly truncated) XML document, or None if there is none."""
    parser = ET.XMLPullParser(events=("start",))
    try:
        parser.feed(head)
        for _event, element in parser.read_events():
            return local_name(element.tag)
    except ET.ParseError:
        return None
    return None


def required_float(element: ET.Element, child: str, **where: object) -> float:
    """The float text of `element`'s child `child`; MapImportError naming it if absent or malformed."""
    node = element.find(child)
    if node is None or node.text is None:
        raise MapImportError(f"<{child}> is missing", **where)
    return parse_float(node.text, child, **where)


def parse_float(text: str, name: str, **where: object) -> float:
    try:
        return float(text)
    except ValueError as exc:
        raise MapImportError(f"{name} is not a number", value=text.strip()[:40], **where) from exc
