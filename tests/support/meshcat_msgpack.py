"""A minimal msgpack reader for Meshcat's packed test hooks and its saved HTML (tests only).

Meshcat's ``_GetPackedTransform`` / ``_GetPackedProperty`` / ``_GetPackedObject`` return the
msgpack message it would send to the browser; ``StaticHtml()`` embeds the messages base64.
Only the msgpack types Meshcat uses are handled.
"""

from __future__ import annotations

import base64
import re
import struct

import numpy as np
from pydrake.geometry import Meshcat


def _unpack(b: bytes, i: int = 0):
    t = b[i]
    if t <= 0x7F:
        return t, i + 1
    if t >= 0xE0:
        return t - 256, i + 1
    if 0x80 <= t <= 0x8F or t == 0xDE:
        n, i = (t & 0x0F, i + 1) if t <= 0x8F else (struct.unpack(">H", b[i + 1:i + 3])[0], i + 3)
        out = {}
        for _ in range(n):
            key, i = _unpack(b, i)
            out[key], i = _unpack(b, i)
        return out, i
    if 0x90 <= t <= 0x9F or t == 0xDC:
        n, i = (t & 0x0F, i + 1) if t <= 0x9F else (struct.unpack(">H", b[i + 1:i + 3])[0], i + 3)
        out = []
        for _ in range(n):
            value, i = _unpack(b, i)
            out.append(value)
        return out, i
    if 0xA0 <= t <= 0xBF:
        n = t & 0x1F
        return b[i + 1:i + 1 + n].decode(), i + 1 + n
    fixed = {0xC0: (None, 1), 0xC2: (False, 1), 0xC3: (True, 1)}
    if t in fixed:
        return fixed[t][0], i + fixed[t][1]
    formats = {0xCA: ">f", 0xCB: ">d", 0xCC: ">B", 0xCD: ">H", 0xCE: ">I", 0xD0: ">b",
               0xD1: ">h", 0xD2: ">i"}
    if t in formats:
        size = struct.calcsize(formats[t])
        return struct.unpack(formats[t], b[i + 1:i + 1 + size])[0], i + 1 + size
    if t in (0xD9, 0xDA):
        n, i = (b[i + 1], i + 2) if t == 0xD9 else (struct.unpack(">H", b[i + 1:i + 3])[0], i + 3)
        return b[i:i + n].decode(), i + n
    raise ValueError(f"msgpack type {t:#x} not handled")


def unpack(b: bytes):
    return _unpack(b)[0]


def transform_of(meshcat: Meshcat, path: str) -> np.ndarray:
    """The 4×4 transform last sent for ``path`` (three.js packs it column-major)."""
    return np.array(unpack(meshcat._GetPackedTransform(path))["matrix"]).reshape(4, 4).T


def property_of(meshcat: Meshcat, path: str, prop: str):
    packed = meshcat._GetPackedProperty(path, prop)
    assert packed, f"no property {prop} at {path}"
    return unpack(packed)["value"]


def animations(html: str) -> dict[str, dict[str, list]]:
    """The saved HTML's animation: path -> track name -> [(frame, value)]."""
    tracks = {}
    for payload in re.findall(r"base64,([A-Za-z0-9+/=]+)", html):
        try:
            message = unpack(base64.b64decode(payload))
        except (ValueError, IndexError, UnicodeDecodeError):
            continue  # an embedded asset (font, image), not a Meshcat command
        if isinstance(message, dict) and message.get("type") == "set_animation":
            for animation in message["animations"]:
                tracks[animation["path"]] = {
                    t["name"]: [(k["time"], k["value"]) for k in t["keys"]]
                    for t in animation["clip"]["tracks"]}
    return tracks
