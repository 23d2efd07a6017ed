"""The service's GLB answer, read with the standard library only (Blender's Python may lack
numpy): the hair's points and groom attributes, and the bust mesh when asked for.

Layout (hairnet/formats/gltf.py, docs/GROOM.md): mesh "hair" with one LINES primitive,
every point once, strand-major; `extras` strand_count n and points_per_strand p; vertex
attributes POSITION, _STRAND_ID, _GROOM_ROOT_UV (uint16 normalised), _GROOM_GUIDE,
_GROOM_WIDTH; an optional mesh "bust" of triangles. Metres, SPEC frame (y up, face +z).
"""

from __future__ import annotations

import array
import json
import struct
from dataclasses import dataclass, field

_TYPES = {5121: "B", 5123: "H", 5125: "I", 5126: "f"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


@dataclass
class Hair:
    """One answer. points : flat n·p·3 floats, metres; per strand lists of n (uv: 2n)."""

    count: int
    points_per_strand: int
    points: array.array
    root_uv: array.array | None = None  # 2n floats in [0, 1]
    guide: list[bool] | None = None
    width: array.array | None = None  # n·p floats, metres
    bust_vertices: array.array | None = None  # 3m floats, metres
    bust_faces: array.array | None = None  # 3k ints
    extras: dict = field(default_factory=dict)


def _accessor(doc: dict, binary: bytes, index: int) -> tuple[array.array, int, bool]:
    """(values as a flat array, components per element, normalized)."""
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    code = _TYPES[acc["componentType"]]
    width = _WIDTH[acc["type"]]
    values = array.array(code)
    size = values.itemsize * width * acc["count"]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    if view.get("byteStride", values.itemsize * width) != values.itemsize * width:
        raise ValueError("interleaved GLB accessors are not supported")
    values.frombytes(binary[start : start + size])
    if struct.pack("=H", 1) != struct.pack("<H", 1):  # big-endian host
        values.byteswap()
    return values, width, bool(acc.get("normalized"))


def read(data: bytes) -> Hair:
    """Parse a GLB written by the service. Raises ValueError when it is not one."""
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF" or version != 2:
        raise ValueError("not a GLB answer")
    json_length, _ = struct.unpack_from("<II", data, 12)
    doc = json.loads(data[20 : 20 + json_length])
    at = 20 + json_length
    bin_length, _ = struct.unpack_from("<II", data, at)
    binary = data[at + 8 : at + 8 + bin_length]

    meshes = {m.get("name"): m for m in doc["meshes"]}
    if "hair" not in meshes:
        raise ValueError("the GLB has no hair mesh")
    mesh = meshes["hair"]
    extras = mesh.get("extras", {})
    n, p = int(extras["strand_count"]), int(extras["points_per_strand"])
    attributes = mesh["primitives"][0]["attributes"]
    points, _, _ = _accessor(doc, binary, attributes["POSITION"])
    hair = Hair(n, p, points, extras=extras)
    if "_GROOM_ROOT_UV" in attributes:
        uv, _, normalized = _accessor(doc, binary, attributes["_GROOM_ROOT_UV"])
        scale = 1.0 / 65535.0 if normalized else 1.0
        hair.root_uv = array.array(
            "f", (uv[2 * i * p + k] * scale for i in range(n) for k in (0, 1))
        )
    if "_GROOM_GUIDE" in attributes:
        guide, _, _ = _accessor(doc, binary, attributes["_GROOM_GUIDE"])
        hair.guide = [guide[i * p] > 0.5 for i in range(n)]
    if "_GROOM_WIDTH" in attributes:
        hair.width, _, _ = _accessor(doc, binary, attributes["_GROOM_WIDTH"])
    if "bust" in meshes:
        primitive = meshes["bust"]["primitives"][0]
        hair.bust_vertices, _, _ = _accessor(doc, binary, primitive["attributes"]["POSITION"])
        hair.bust_faces, _, _ = _accessor(doc, binary, primitive["indices"])
    return hair
