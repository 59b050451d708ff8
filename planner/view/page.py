"""The self-contained HTML page: three.js, the viewer script and the motion's data, inlined.

Nothing is loaded from the network. The page holds two gzip-compressed, base64-encoded blobs in
``<script type="application/octet-stream">`` elements (base64 has no ``<``, so no text can close
them early): the vendored three.js module build (:data:`THREE_FILE`) and the data, decompressed
by the browser's ``DecompressionStream`` and imported from a ``blob:`` URL; then the viewer
(``viewer.js``) builds the scene. The data is one binary container:

    uint32 (little-endian) L | L bytes of JSON header | zero padding to 4 bytes | arrays

the header naming each array's byte offset (from the start of the arrays), element count and
type (``f4`` float32, ``u4`` uint32): mesh vertices [m] and triangles, per-frame joint poses
(F × (n + b) × 12 float32: the rotation's rows and the translation of T_1 … T_n, then of the b
= ``header["bodies"]`` frames carrying a grasped object), frame times [s] and the hand path
[m]. float32 keeps 0.1 µm at 1 m, far below a pixel.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
from importlib import resources

import numpy as np

from planner.errors import InvalidInput

__all__ = ["render", "MAX_PAGE_BYTES", "THREE_FILE", "THREE_VERSION"]

#: The largest page written [bytes].
MAX_PAGE_BYTES = 10_000_000
#: The vendored three.js module build (npm ``three``), MIT licence in ``vendor/three.LICENSE``.
THREE_FILE = "vendor/three.module.min.js"
THREE_VERSION = "0.170.0"


def _asset(name: str) -> bytes:
    """Return the bytes of a file of this package."""
    return resources.files("planner.view").joinpath(name).read_bytes()


def _blob(data: bytes) -> str:
    """Return ``data`` gzip-compressed (level 9, no timestamp) and base64-encoded."""
    return base64.b64encode(gzip.compress(data, compresslevel=9, mtime=0)).decode("ascii")


def pack(header: dict, arrays: list[np.ndarray]) -> bytes:
    """Return the binary container of ``header`` and ``arrays`` (module docstring).

    ``header["arrays"]`` is set to [{offset, count, type}] in the order of ``arrays``, each a
    float32 or uint32 array (any shape, flattened).
    """
    records, parts, offset = [], [], 0
    for a in arrays:
        kind = {np.dtype(np.float32): "f4", np.dtype(np.uint32): "u4"}.get(a.dtype)
        if kind is None:
            raise InvalidInput(f"view data: arrays must be float32 or uint32, got {a.dtype}")
        raw = np.ascontiguousarray(a).astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
        records.append({"offset": offset, "count": int(a.size), "type": kind})
        parts.append(raw)
        offset += len(raw)  # 4-byte elements keep every offset aligned
    head = json.dumps({**header, "arrays": records}, allow_nan=False).encode("utf-8")
    head += b" " * (-len(head) % 4)
    return len(head).to_bytes(4, "little") + head + b"".join(parts)


def render(header: dict, arrays: list[np.ndarray], *, title: str) -> str:
    """Return the page: the template with three.js, the viewer and the packed data inlined.

    Raises
    ------
    InvalidInput
        The page would exceed :data:`MAX_PAGE_BYTES` (with its size and what makes it large).
    """
    data = _blob(pack(header, arrays))
    three = _blob(_asset(THREE_FILE))
    viewer = _asset("viewer.js").decode("utf-8")
    page = (  # the title last: nothing it holds is substituted again
        _asset("page.html")
        .decode("utf-8")
        .replace("{{three}}", three)
        .replace("{{data}}", data)
        .replace("{{viewer}}", viewer)
        .replace("{{three_version}}", THREE_VERSION)
        .replace("{{title}}", html.escape(title))
    )
    size = len(page.encode("utf-8"))
    if size > MAX_PAGE_BYTES:
        raise InvalidInput(
            f"the page would be {size / 1e6:.1f} MB, over the {MAX_PAGE_BYTES / 1e6:g} MB budget "
            f"(data {len(data) / 1e6:.1f} MB): use fewer frames (fps=, max_frames=) or the "
            "collision meshes (visual=False)"
        )
    return page
