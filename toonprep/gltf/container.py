"""Reading and writing the glTF 2.0 containers: the GLB binary envelope, JSON text, buffer and image URIs.

Everything here works on bytes and plain dicts; nothing decodes accessors. Every size read from a file is
checked against the real size before anything is allocated, and every URI is resolved inside the asset's folder
unless the caller allows otherwise.
"""

from __future__ import annotations

import base64
import json
import math
import os
import struct
import urllib.parse
from pathlib import Path
from typing import Any

from ..errors import ToonprepError

GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942


def parse_glb(data: bytes | memoryview) -> tuple[dict[str, Any], bytes | memoryview | None]:
    """Split a GLB file into its JSON dict and its BIN chunk (``None`` when absent).

    The BIN chunk is returned whole, padding included, so that writing it back is bit-exact. It is a slice of
    ``data``: a copy when ``data`` is ``bytes``, a view of it without a copy when ``data`` is a memoryview.
    """
    if len(data) < 12:
        raise ToonprepError("not a GLB file: shorter than the 12-byte header")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != GLB_MAGIC:
        raise ToonprepError("not a GLB file: wrong magic (expected 'glTF')")
    if version != 2:
        raise ToonprepError(f"unsupported GLB version {version} (only glTF 2.0 is supported)")
    if length > len(data):
        raise ToonprepError(f"truncated GLB: header says {length} bytes, file has {len(data)}")
    chunks: list[tuple[int, bytes | memoryview]] = []
    offset = 12
    while offset < length:
        if offset + 8 > length:
            raise ToonprepError(f"truncated GLB: chunk header at byte {offset} runs past the end")
        chunk_length, chunk_type = struct.unpack_from("<II", data, offset)
        start = offset + 8
        if start + chunk_length > length:
            raise ToonprepError(
                f"GLB chunk at byte {offset} claims {chunk_length} bytes but only {length - start} remain"
            )
        chunks.append((chunk_type, data[start : start + chunk_length]))
        offset = start + chunk_length
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise ToonprepError("GLB has no JSON chunk first")
    document = parse_json(bytes(chunks[0][1]))
    binary = None
    if len(chunks) > 1 and chunks[1][0] == CHUNK_BIN:
        binary = chunks[1][1]
    return document, binary


def _no_constant(name: str) -> float:
    raise ToonprepError(f"glTF JSON holds {name}, which JSON does not allow")


def _finite_float(text: str) -> float:
    value = float(text)
    if math.isinf(value):  # it would be written back as Infinity: not JSON
        raise ToonprepError(f"glTF JSON number {text[:40]} is out of the range of a double")
    return value


def parse_json(text: bytes) -> dict[str, Any]:
    """Parse glTF JSON text (UTF-8, a BOM tolerated) into a dict; bad syntax is a :class:`ToonprepError`, and so are
    NaN / Infinity (Python's json reads them, JSON has no such tokens) and numbers beyond a double's range."""
    try:
        value = json.loads(text.decode("utf-8-sig"), parse_constant=_no_constant, parse_float=_finite_float)
    except UnicodeDecodeError as err:
        raise ToonprepError(f"glTF JSON is not valid UTF-8 (byte {err.start})") from None
    except json.JSONDecodeError as err:
        raise ToonprepError(f"glTF JSON syntax error at line {err.lineno} column {err.colno}: {err.msg}") from None
    except RecursionError:
        raise ToonprepError("glTF JSON is nested too deeply") from None
    if not isinstance(value, dict):
        raise ToonprepError("glTF JSON must be an object at the top level")
    asset = value.get("asset")
    if not isinstance(asset, dict) or not isinstance(asset.get("version"), str):
        raise ToonprepError("glTF JSON has no asset.version: not a glTF 2.0 file")
    if not asset["version"].startswith("2."):
        raise ToonprepError(f"unsupported glTF version {asset['version']!r} (only 2.x is supported)")
    return value


def dump_json(document: dict[str, Any], indent: int | None = None) -> bytes:
    """Serialise the JSON dict: compact for GLB, indented for .gltf; floats keep their exact repr. A NaN or infinite
    number (which JSON cannot hold) is a :class:`ToonprepError`, never an unreadable file."""
    separators = (",", ":") if indent is None else (",", ": ")
    try:
        text = json.dumps(document, ensure_ascii=False, separators=separators, indent=indent, allow_nan=False)
    except ValueError as err:
        raise ToonprepError(f"the glTF JSON to write holds a NaN or infinite number ({err})") from None
    return text.encode("utf-8")


def build_glb(document: dict[str, Any], binary: bytes | list[bytes] | None) -> bytes:
    """Assemble a GLB: JSON chunk padded with spaces, BIN chunk padded with zeros, both to 4 bytes.

    ``binary`` may be a list of byte strings, the BIN chunk's parts in order: the file is then assembled with a
    single copy of the data, without joining the parts first."""
    return b"".join(glb_parts(document, binary))


def glb_parts(document: dict[str, Any], binary: bytes | list[bytes] | None) -> list[bytes]:
    """The bytes of :func:`build_glb`'s file as a list of parts in order (the BIN chunk's parts themselves, not
    copies), for a writer that writes them one after another instead of joining them."""
    text = dump_json(document)
    text += b" " * (-len(text) % 4)
    parts = [struct.pack("<II", len(text), CHUNK_JSON), text]
    if binary is not None:
        chunks = binary if isinstance(binary, list) else [binary]
        size = sum(len(chunk) for chunk in chunks)
        parts += [struct.pack("<II", size + -size % 4, CHUNK_BIN), *chunks, b"\0" * (-size % 4)]
    length = 12 + sum(len(part) for part in parts)
    return [struct.pack("<4sII", GLB_MAGIC, 2, length), *parts]


def decode_data_uri(uri: str) -> tuple[bytes, str | None]:
    """Decode a ``data:`` URI into (bytes, mime type)."""
    header, _, payload = uri.partition(",")
    mime = header[5:].split(";")[0] or None
    try:
        if header.endswith(";base64"):
            return base64.b64decode(payload, validate=False), mime
        return urllib.parse.unquote_to_bytes(payload), mime
    except ValueError:
        raise ToonprepError("a data: URI holds invalid base64") from None


def encode_data_uri(data: bytes, mime: str = "application/octet-stream") -> str:
    """Encode bytes as a base64 ``data:`` URI."""
    return f"data:{mime};base64," + base64.b64encode(data).decode("ascii")


def resolve_uri(uri: str, base_dir: Path, allow_outside: bool = False) -> Path:
    """Map a relative URI to a file inside ``base_dir``; refuse remote, absolute and escaping URIs.

    With ``allow_outside`` absolute paths and ``..`` are accepted (still no network access).
    """
    parsed = urllib.parse.urlsplit(uri)
    if parsed.scheme and len(parsed.scheme) > 1:  # one letter would be a Windows drive
        raise ToonprepError(f"refusing remote or non-file URI {uri!r}: only relative file paths are read")
    relative = urllib.parse.unquote(parsed.path)
    candidate = Path(relative)
    if candidate.is_absolute() or (parsed.scheme and len(parsed.scheme) == 1):
        if not allow_outside:
            raise ToonprepError(f"refusing absolute URI {uri!r}: only paths inside the asset's folder are read")
        return candidate
    path = (base_dir / candidate).resolve()
    root = base_dir.resolve()
    if not allow_outside and os.path.commonpath([root, path]) != str(root):
        raise ToonprepError(f"refusing URI {uri!r}: it leaves the asset's folder")
    return path


def read_uri(uri: str, base_dir: Path, allow_outside: bool = False, limit: int | None = None) -> bytes:
    """Bytes behind a buffer or image URI (data URI or a file inside ``base_dir``).

    ``limit`` refuses files larger than that many bytes before reading them.
    """
    if uri.startswith("data:"):
        return decode_data_uri(uri)[0]
    path = resolve_uri(uri, base_dir, allow_outside)
    try:
        size = path.stat().st_size
        if limit is not None and size > limit:
            raise ToonprepError(f"{uri!r} is {size} bytes, more than the {limit} allowed")
        return path.read_bytes()
    except OSError as err:
        raise ToonprepError(f"cannot read {uri!r}: {err.strerror}") from None
