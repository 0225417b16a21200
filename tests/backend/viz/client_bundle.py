"""viser's client page, unpacked: the page inlines its JavaScript and CSS as one zstd-compressed
blob in a base-88 text attribute (``<script data-p=... data-ss=... data-cs=...>``); this decodes
it as the page's own loader does, so the URLs inside the code can be read."""

from __future__ import annotations

import html
import re

import zstandard

ALPHABET = (
    "!#$%()*+,-./0123456789:;=?@ABCDEFGHIJKLMNOPQRSTUVWXYZ[\\]^_abcdefghijklmnopqrstuvwxyz{|}~"
)
_DIGIT = {c: i for i, c in enumerate(ALPHABET)}
_BLOB = re.compile(r'<script data-p="(.*?)" data-ss="(\d+)" data-cs="(\d+)">', re.S)


def base88(text: str) -> bytes:
    """Bytes of the page's base-88 text: 5 characters per 4 bytes, a short group at the end."""
    out = bytearray()
    whole = len(text) - len(text) % 5
    for i in range(0, whole, 5):
        value = 0
        for ch in text[i : i + 5]:
            value = value * 88 + _DIGIT[ch]
        out += value.to_bytes(4, "big")
    rest = text[whole:]
    if rest:
        value = 0
        for ch in rest:
            value = value * 88 + _DIGIT[ch]
        out += value.to_bytes(len(rest) - 1, "big")
    return bytes(out)


def unpack_page(page: str) -> tuple[str, str]:
    """(css, javascript) inlined in viser's ``index.html``.

    Raises:
        ValueError: the page holds no such blob.
    """
    match = _BLOB.search(page)
    if match is None:
        raise ValueError("no inlined client bundle in the page")
    blob, css_size, js_size = (
        html.unescape(match.group(1)),
        int(match.group(2)),
        int(match.group(3)),
    )
    data = zstandard.ZstdDecompressor().decompress(base88(blob), max_output_size=css_size + js_size)
    return data[:css_size].decode(), data[css_size:].decode()


def url_hosts(text: str) -> set[str]:
    """Host names of the ``http(s)://`` URLs in ``text``."""
    return set(re.findall(r"https?://([A-Za-z0-9.-]+)", text))
