"""Strands as binary glTF 2.0 (GLB) (SPEC §7).

glTF has no curve primitive, so the hairstyle is **one indexed LINES primitive** (mode 1):

- ``POSITION`` (VEC3 float32, with min/max): every point once, strand-major, so vertex
  ``i · p + j`` is point ``j`` of strand ``i`` (root ``j = 0``);
- ``indices`` (uint32): the pairs ``(i·p + j, i·p + j + 1)`` for ``j < p − 1`` join the
  consecutive points of each strand and never two strands;
- ``COLOR_0`` (optional, VEC4 unsigned byte normalised, linear RGBA): per vertex;
- ``_STRAND_ID`` (optional, SCALAR float32): the strand index of every vertex. glTF allows
  UNSIGNED_INT only for indices (validator: MESH_PRIMITIVE_ATTRIBUTES_ACCESSOR_UNSIGNED_INT)
  and wants every attribute element 4-byte aligned (MESH_PRIMITIVE_ACCESSOR_UNALIGNED), so
  a uint16 would take 4 bytes anyway; float32 is exact for indices below 2^24 (16.7 M);
  it is the groom's `groom_id`;
- with a `Groom` (`hairnet.formats.groom`, docs/GROOM.md), per vertex, the strand's value
  repeated on each of its points, as glTF has no per-primitive attributes:
  ``_GROOM_ROOT_UV`` (VEC2 unsigned short normalised: scalp (u, v), 1/65535 steps, 4
  bytes a vertex), ``_GROOM_GUIDE`` (SCALAR float32, 1 guide, 0 interpolated) and
  ``_GROOM_WIDTH`` (SCALAR float32, metres, root-to-tip taper); the groom's colours go
  to ``COLOR_0``. They add 12 bytes a point (36 MB at 30,000 × 100);
- the mesh's ``extras`` carry ``strand_count`` and ``points_per_strand`` (and ``units``),
  and with a groom ``groom``: the Alembic names of the attributes above.

The optional bust is a second node ``bust`` with its own mesh: one TRIANGLES primitive with
POSITION, NORMAL and uint32 indices. glTF's frame is y up, +z forward, metres: the SPEC §1
frame exactly, so no node carries a transform.

The GLB is written by hand (a JSON chunk and a BIN chunk, every buffer view 4-byte
aligned); it passes the Khronos validator with 0 errors and 0 warnings
(`tools/gltf-validator`). Its costs: docs/BENCHMARKS.md, "Format writers and readers".
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np

from ._strands import bounds, dense
from .groom import ROOT_WIDTH, TIP_WIDTH, VERSION, Groom, taper

__all__ = ["dumps", "line_indices", "loads", "loads_groom", "read", "read_glb", "write"]

_GLB_MAGIC = b"glTF"
_JSON_CHUNK = 0x4E4F534A  # "JSON"
_BIN_CHUNK = 0x004E4942  # "BIN\0"
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_BYTE, _UBYTE, _SHORT, _USHORT, _UINT, _FLOAT = 5120, 5121, 5122, 5123, 5125, 5126
_DTYPES = {
    _BYTE: "i1",
    _UBYTE: "u1",
    _SHORT: "<i2",
    _USHORT: "<u2",
    _UINT: "<u4",
    _FLOAT: "<f4",
}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_LINES, _TRIANGLES = 1, 4

HAIR_COLOR = (0.09, 0.05, 0.025, 1.0)  # linear RGBA, dark brown
SKIN_COLOR = (0.80, 0.62, 0.52, 1.0)  # linear RGBA


class _Builder:
    """Collects buffer views and accessors of one GLB's single binary buffer."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []
        self.size = 0
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def add(
        self,
        array: np.ndarray,
        kind: str,
        target: int,
        normalized: bool = False,
        min_max: bool = False,
    ) -> int:
        """Append one tightly packed array as a view plus an accessor; returns its index.

        array : (count,) or (count, width) of a glTF component dtype; `min_max`
            only for (count, 3)
        """
        component = {np.dtype(v): k for k, v in _DTYPES.items()}[array.dtype.newbyteorder("<")]
        data = np.ascontiguousarray(array, array.dtype.newbyteorder("<")).tobytes()
        self.views.append(
            {"buffer": 0, "byteOffset": self.size, "byteLength": len(data), "target": target}
        )
        self.chunks.append(data)
        self.size += len(data)
        pad = -self.size % 4
        if pad:
            self.chunks.append(b"\0" * pad)
            self.size += pad
        accessor: dict[str, Any] = {
            "bufferView": len(self.views) - 1,
            "componentType": component,
            "count": len(array),
            "type": kind,
        }
        if normalized:
            accessor["normalized"] = True
        if min_max:  # float32 values are exact in JSON doubles: min/max match the data
            lo, hi = bounds(array)
            accessor["min"] = [float(v) for v in lo]
            accessor["max"] = [float(v) for v in hi]
        self.accessors.append(accessor)
        return len(self.accessors) - 1


def line_indices(n: int, p: int) -> np.ndarray:
    """Indices of the LINES primitive: consecutive points of each strand.

    returns : (n · (p − 1) · 2,) uint32, pairs (i·p + j, i·p + j + 1)
    """
    first = (np.arange(n, dtype=np.uint32)[:, None] * p + np.arange(p - 1, dtype=np.uint32)).ravel()
    return np.stack([first, first + 1], axis=1).ravel()


def _vertex_colors(colors, n: int, p: int) -> np.ndarray:
    """Per-strand or per-vertex colours as (n · p, 4) uint8 RGBA."""
    c = np.asarray(colors, np.float32)
    if c.ndim == 2 and c.shape[0] == n and c.shape[1] in (3, 4):
        c = np.broadcast_to(c[:, None, :], (n, p, c.shape[1]))
    if c.shape not in ((n, p, 3), (n, p, 4)):
        raise ValueError(
            f"colors must be (n, 3|4) per strand or (n, p, 3|4) per point for n={n}, p={p}; "
            f"got {c.shape}"
        )
    if not np.isfinite(c).all():
        raise ValueError("colors contain NaN or infinite values")
    rgba = np.full((n, p, 4), 255, np.uint8)
    rgba[..., : c.shape[-1]] = np.rint(np.clip(c, 0.0, 1.0) * 255.0).astype(np.uint8)
    return rgba.reshape(n * p, 4)


def dumps(
    strands: np.ndarray,
    bust_mesh: Any = None,
    colors: np.ndarray | None = None,
    strand_ids: bool = True,
    groom: Groom | None = None,
    root_width: float = ROOT_WIDTH,
    tip_width: float = TIP_WIDTH,
) -> bytes:
    """Encode strands (and optionally the bust) as one GLB.

    strands : (n, p, 3) float, metres, n ≥ 1 and p ≥ 2 (or a list of n (p, 3) arrays)
    bust_mesh : None, or a triangle mesh such as `hairnet.bust.Bust().mesh()`: any object
        with `vertices` (m, 3) and `faces` (k, 3) (and `vertex_normals` (m, 3), if present,
        for shading), metres
    colors : None (the material's dark brown), (3,) or (4,) one colour for all hair,
        (n, 3|4) per strand, or (n, p, 3|4) per point; linear RGB(A) in [0, 1]
    strand_ids : add the `_STRAND_ID` vertex attribute
    groom : None, or the strands' `Groom`: adds the `_GROOM_*` attributes; its colours
        are used when `colors` is None
    root_width, tip_width : metres, the `_GROOM_WIDTH` taper (with a groom only)
    returns : GLB bytes
    """
    points = dense(strands)
    n, p = points.shape[:2]
    if p < 2:
        raise ValueError(f"glTF lines need at least 2 points per strand, got {p}")
    if n * p >= 2**32 - 1:
        raise ValueError("too many points for uint32 indices")

    if groom is not None:
        groom.check(n, p)
        if colors is None:
            colors = groom.colors
    b = _Builder()
    hair_color = list(HAIR_COLOR)
    attributes = {"POSITION": b.add(points.reshape(n * p, 3), "VEC3", _ARRAY_BUFFER, min_max=True)}
    if colors is not None:
        c = np.asarray(colors, np.float64)
        if c.shape in ((3,), (4,)):  # one colour: the material's, no vertex attribute
            if not np.isfinite(c).all():
                raise ValueError("colors contain NaN or infinite values")
            hair_color[: len(c)] = np.clip(c, 0.0, 1.0).tolist()
        else:
            rgba = _vertex_colors(c, n, p)
            attributes["COLOR_0"] = b.add(rgba, "VEC4", _ARRAY_BUFFER, normalized=True)
            hair_color = [1.0, 1.0, 1.0, 1.0]  # COLOR_0 multiplies the base colour
    if strand_ids:
        ids = np.repeat(np.arange(n, dtype=np.float32), p)
        attributes["_STRAND_ID"] = b.add(ids, "SCALAR", _ARRAY_BUFFER)
    extras: dict[str, Any] = {"strand_count": n, "points_per_strand": p, "units": "metres"}
    if groom is not None:
        uv = np.rint(groom.root_uv.astype(np.float64) * 65535.0).astype(np.uint16)
        attributes["_GROOM_ROOT_UV"] = b.add(
            np.repeat(uv, p, axis=0), "VEC2", _ARRAY_BUFFER, normalized=True
        )
        guide = np.repeat(groom.guide.astype(np.float32), p)
        attributes["_GROOM_GUIDE"] = b.add(guide, "SCALAR", _ARRAY_BUFFER)
        widths = taper(np.full(n, p), root_width, tip_width)
        attributes["_GROOM_WIDTH"] = b.add(widths, "SCALAR", _ARRAY_BUFFER)
        extras["groom"] = {
            "version": list(VERSION),
            "attributes": {
                "groom_id": "_STRAND_ID" if strand_ids else None,
                "groom_root_uv": "_GROOM_ROOT_UV",
                "groom_guide": "_GROOM_GUIDE",
                "groom_width": "_GROOM_WIDTH",
                "groom_color": "COLOR_0" if "COLOR_0" in attributes else None,
            },
            "guides": int(groom.guide.sum()),
        }
    indices = b.add(line_indices(n, p), "SCALAR", _ELEMENT_ARRAY_BUFFER)

    materials = [
        {
            "name": "hair",
            "pbrMetallicRoughness": {
                "baseColorFactor": hair_color,
                "metallicFactor": 0.0,
                "roughnessFactor": 0.6,
            },
        }
    ]
    meshes: list[dict[str, Any]] = [
        {
            "name": "hair",
            "primitives": [
                {"attributes": attributes, "indices": indices, "mode": _LINES, "material": 0}
            ],
            "extras": extras,
        }
    ]
    nodes: list[dict[str, Any]] = [{"name": "hair", "mesh": 0}]

    if bust_mesh is not None:
        vertices = np.ascontiguousarray(bust_mesh.vertices, np.float32)
        faces = np.ascontiguousarray(bust_mesh.faces, np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
            raise ValueError(f"bust vertices must be (m, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise ValueError(f"bust faces must be (k, 3), got {faces.shape}")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError("bust faces index vertices that do not exist")
        bust_attributes = {"POSITION": b.add(vertices, "VEC3", _ARRAY_BUFFER, min_max=True)}
        normals = getattr(bust_mesh, "vertex_normals", None)
        if normals is not None:
            normals = np.asarray(normals, np.float64)
            length = np.linalg.norm(normals, axis=1, keepdims=True)
            if normals.shape == vertices.shape and (np.abs(length - 1.0) < 1e-3).all():
                normals = (normals / length).astype(np.float32)
                bust_attributes["NORMAL"] = b.add(normals, "VEC3", _ARRAY_BUFFER)
        bust_indices = b.add(faces.astype(np.uint32).ravel(), "SCALAR", _ELEMENT_ARRAY_BUFFER)
        materials.append(
            {
                "name": "skin",
                "pbrMetallicRoughness": {
                    "baseColorFactor": list(SKIN_COLOR),
                    "metallicFactor": 0.0,
                    "roughnessFactor": 0.8,
                },
            }
        )
        meshes.append(
            {
                "name": "bust",
                "primitives": [
                    {
                        "attributes": bust_attributes,
                        "indices": bust_indices,
                        "mode": _TRIANGLES,
                        "material": 1,
                    }
                ],
            }
        )
        nodes.append({"name": "bust", "mesh": 1})

    gltf = {
        "asset": {"version": "2.0", "generator": "hairnet.formats.gltf"},
        "scene": 0,
        "scenes": [{"name": "hairstyle", "nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": b.size}],
    }
    text = json.dumps(gltf, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 4)  # the JSON chunk is padded with spaces
    length = 12 + 8 + len(text) + 8 + b.size
    return b"".join(
        [
            struct.pack("<4sII", _GLB_MAGIC, 2, length),
            struct.pack("<II", len(text), _JSON_CHUNK),
            text,
            struct.pack("<II", b.size, _BIN_CHUNK),
            *b.chunks,
        ]
    )


def read_glb(data: bytes) -> tuple[dict[str, Any], memoryview]:
    """Split a GLB into its JSON document and its BIN chunk.

    returns : (glTF JSON as a dict, BIN chunk bytes, empty when absent)
    Raises ValueError on a bad magic, version, length or chunk layout.
    """
    data = memoryview(data).cast("B")
    if len(data) < 20:
        raise ValueError(f"GLB too short: {len(data)} bytes")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != _GLB_MAGIC:
        raise ValueError(f"not a GLB: magic {bytes(magic)!r}, expected b'glTF'")
    if version != 2:
        raise ValueError(f"GLB version {version} is not supported (need 2)")
    if length != len(data):
        raise ValueError(f"GLB header says {length} bytes, data has {len(data)}: truncated?")
    json_length, json_type = struct.unpack_from("<II", data, 12)
    if json_type != _JSON_CHUNK:
        raise ValueError("GLB's first chunk is not JSON")
    if 20 + json_length > length:
        raise ValueError("GLB JSON chunk runs past the end of the data: truncated")
    try:
        gltf = json.loads(bytes(data[20 : 20 + json_length]).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"GLB JSON chunk is not valid JSON: {err}") from None
    if not isinstance(gltf, dict):
        raise ValueError("GLB JSON chunk is not a JSON object")
    at = 20 + json_length + (-json_length % 4)
    binary = data[0:0]
    if at + 8 <= length:
        bin_length, bin_type = struct.unpack_from("<II", data, at)
        if bin_type == _BIN_CHUNK:
            if at + 8 + bin_length > length:
                raise ValueError("GLB BIN chunk runs past the end of the data: truncated")
            binary = data[at + 8 : at + 8 + bin_length]
    return gltf, binary


def _accessor(gltf: dict[str, Any], binary: memoryview, index: int, what: str) -> np.ndarray:
    """The data of one accessor as a (count, width) array (a copy), bounds checked."""
    try:
        acc = gltf["accessors"][index]
        comp, kind, count = acc["componentType"], acc["type"], int(acc["count"])
        view = gltf["bufferViews"][acc["bufferView"]]
        external = view.get("buffer", 0) != 0 or "uri" in gltf["buffers"][0]
        offset = int(view.get("byteOffset", 0))
        start = offset + int(acc.get("byteOffset", 0))
        view_end = offset + int(view["byteLength"])
        sparse = "sparse" in acc
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as err:
        raise ValueError(f"glTF {what} accessor {index} is incomplete: {err!r}") from None
    if sparse:
        raise ValueError(f"glTF {what} accessor is sparse: not supported")
    if comp not in _DTYPES or kind not in _WIDTH:
        raise ValueError(f"glTF {what} accessor has componentType {comp} / type {kind}")
    if external:
        raise ValueError(f"glTF {what} data is not in the GLB's BIN chunk")
    dtype = np.dtype(_DTYPES[comp])
    width = _WIDTH[kind]
    element = dtype.itemsize * width
    try:
        stride = int(view.get("byteStride", element))
    except (TypeError, ValueError):
        raise ValueError(f"glTF {what} buffer view has a bad byteStride") from None
    end = start + (count - 1) * stride + element if count > 0 else start
    if count < 0 or start < 0 or stride < element or end > view_end or view_end > len(binary):
        raise ValueError(f"glTF {what} accessor reaches past its buffer view or the BIN chunk")
    if count == 0:
        return np.zeros((0, width), dtype)
    array = np.ndarray(
        (count, width), dtype, buffer=binary, offset=start, strides=(stride, dtype.itemsize)
    )
    return array.copy()


def loads(data: bytes) -> np.ndarray:
    """Decode the strands of a GLB written by `dumps`.

    The hair mesh is the first mesh whose `extras` have `strand_count` n and
    `points_per_strand` p; its LINES primitive must hold n · p positions and indices that
    join exactly the consecutive points of each strand (in any order or direction).
    Node transforms are ignored: positions are returned as stored.

    data : GLB bytes
    returns : (n, p, 3) float32, metres
    Raises ValueError, naming the problem, on anything else.
    """
    gltf, binary = read_glb(data)
    try:
        return _hair_from(gltf, binary)
    except (KeyError, IndexError, TypeError, AttributeError) as err:
        raise ValueError(f"GLB JSON is malformed: {err!r}") from None


def _hair_from(gltf: dict[str, Any], binary: memoryview) -> np.ndarray:
    """The strands of a parsed GLB; see `loads`."""
    for mesh in gltf.get("meshes", []):
        extras = mesh.get("extras") or {}
        if "strand_count" in extras and "points_per_strand" in extras:
            break
    else:
        raise ValueError("GLB has no hair mesh (no mesh extras with strand_count)")
    try:
        n, p = int(extras["strand_count"]), int(extras["points_per_strand"])
    except (TypeError, ValueError):
        raise ValueError(f"GLB hair extras are not integers: {extras}") from None
    if n < 1 or p < 2:
        raise ValueError(f"GLB hair extras give {n} strands of {p} points")
    lines = [pr for pr in mesh.get("primitives", []) if pr.get("mode", _TRIANGLES) == _LINES]
    if len(lines) != 1:
        raise ValueError(f"GLB hair mesh must have one LINES primitive, found {len(lines)}")
    primitive = lines[0]
    if "POSITION" not in primitive.get("attributes", {}) or "indices" not in primitive:
        raise ValueError("GLB hair primitive lacks POSITION or indices")

    pos_index = primitive["attributes"]["POSITION"]
    positions = _accessor(gltf, binary, pos_index, "POSITION")
    if gltf["accessors"][pos_index]["componentType"] != _FLOAT or positions.shape[1] != 3:
        raise ValueError("GLB hair POSITION must be VEC3 float32")
    if len(positions) != n * p:
        raise ValueError(
            f"GLB hair POSITION has {len(positions)} vertices, extras say {n} × {p} = {n * p}"
        )
    indices = _accessor(gltf, binary, primitive["indices"], "indices")
    if indices.dtype.kind != "u" or indices.shape[1] != 1:
        raise ValueError("GLB hair indices must be unsigned SCALAR")
    pairs = indices.reshape(-1).astype(np.int64)
    if len(pairs) != 2 * n * (p - 1):
        raise ValueError(
            f"GLB hair has {len(pairs)} indices, {n} strands of {p} points need {2 * n * (p - 1)}"
        )
    a, b = pairs[0::2], pairs[1::2]
    lo, hi = np.minimum(a, b), np.maximum(a, b)  # a segment may run either way
    joins_neighbours = (hi < n * p).all() and (hi - lo == 1).all() and (lo % p != p - 1).all()
    if not joins_neighbours or (np.bincount(lo, minlength=n * p) > 1).any():
        raise ValueError(
            "GLB hair indices do not join the consecutive points of each strand "
            f"({n} strands × {p} points)"
        )
    if not np.isfinite(positions).all():
        raise ValueError("GLB hair POSITION contains NaN or infinite values")
    return np.ascontiguousarray(positions, np.float32).reshape(n, p, 3)


def loads_groom(data: bytes) -> dict[str, np.ndarray]:
    """The groom attributes of a GLB written by `dumps` with a groom, by Alembic name.

    returns : groom_id (n,) int64, groom_root_uv (n, 2) float32, groom_guide (n,) bool
        (each strand's root vertex), groom_width (n, p) float32 metres; the ones present
    """
    gltf, binary = read_glb(data)
    mesh = next(m for m in gltf.get("meshes", []) if "groom" in (m.get("extras") or {}))
    n, p = int(mesh["extras"]["strand_count"]), int(mesh["extras"]["points_per_strand"])
    attributes = mesh["primitives"][0]["attributes"]
    out: dict[str, np.ndarray] = {}
    for name, key in mesh["extras"]["groom"]["attributes"].items():
        if key is None or key == "COLOR_0":
            continue
        acc = gltf["accessors"][attributes[key]]
        values = _accessor(gltf, binary, attributes[key], key).astype(np.float32)
        if acc.get("normalized"):
            values = values / np.float32(np.iinfo(_DTYPES[acc["componentType"]]).max)
        values = values.reshape(n, p, -1)
        if name == "groom_width":
            out[name] = values[..., 0]
        elif name == "groom_root_uv":
            out[name] = values[:, 0, :]
        elif name == "groom_guide":
            out[name] = values[:, 0, 0] > 0.5
        else:
            out[name] = values[:, 0, 0].astype(np.int64)
    return out


def read(path: str | Path) -> np.ndarray:
    """Read the strands of a GLB file. returns : (n, p, 3) float32, metres."""
    return loads(Path(path).read_bytes())


def write(path: str | Path, strands: np.ndarray, **options) -> None:
    """Write strands as a GLB file; `options` as for `dumps`."""
    Path(path).write_bytes(dumps(strands, **options))
