"""Alembic for Unreal Engine's groom importer: a hair Curves object → `.abc` with the
groom attributes as geometry parameters (docs/GROOM.md).

Blender's own Alembic exporter (4.2 … 5.0, the versions tried) writes a Curves object's
points and widths but none of its attributes, so `groom_root_uv`, `groom_guide` and
`groom_id` would be lost. This module writes the file itself through PyAlembic, the
Alembic project's Python bindings, which Blender does not ship: the `alembic3d` wheel on
PyPI (CPython 3.10–3.14), installed for Blender's Python or into a folder named in the
add-on's panel. Layout, as Unreal's translator reads it (one group, all scopes explicit):

    /<name>              Xform, identity
      /<name>_curves     Curves: linear, non-periodic, no basis; P (metres, y up),
                         nVertices, width (vertex scope), and in .arbGeomParams:
                         groom_width (float, vertex), groom_root_uv (float2, uniform),
                         groom_guide and groom_id (int32, uniform),
                         groom_version_major/minor (int16, constant: 1, 4)

Only curves: Unreal sends a file with any polygon mesh to its geometry-cache importer.
"""

from __future__ import annotations

import array
import importlib
import os
import sys
from dataclasses import dataclass

GROOM_VERSION = (1, 4)  # Unreal's Alembic groom schema, as hairnet/formats/groom.py
INSTALL_HINT = (
    "install the alembic3d wheel for this Blender's Python "
    "(`<blender python> -m pip install alembic3d`), or `pip install --target FOLDER "
    "alembic3d` with the same Python version and set FOLDER as the panel's Alembic library"
)

_LIBRARIES: dict[str, tuple | None] = {}


def library(folder: str = "") -> tuple | None:
    """(Abc, AbcGeom, imath) of an importable PyAlembic: `alembic3d` (PyPI), or upstream's
    `alembic` module (not SQLAlchemy's migration tool of that name); None without one.
    `folder`: an extra place to look, added to sys.path."""
    key = os.path.abspath(folder) if folder else ""
    if key in _LIBRARIES and _LIBRARIES[key] is not None:
        return _LIBRARIES[key]
    if key and os.path.isdir(key) and key not in sys.path:
        sys.path.append(key)
    found = None
    for name in ("alembic3d", "alembic"):
        try:
            module = importlib.import_module(name)
            abc_, geom = getattr(module, "Abc", None), getattr(module, "AbcGeom", None)
            if abc_ is None or geom is None:
                continue  # e.g. SQLAlchemy's alembic
            imath = importlib.import_module("imath")
        except ImportError:
            continue
        found = (abc_, geom, imath)
        break
    _LIBRARIES[key] = found
    return found


def library_name(lib: tuple) -> str:
    return lib[0].__name__.split(".")[0]


@dataclass
class Groom:
    """What goes into the file (standard-library arrays: Debian's Blender has no numpy).
    n curves, m points in all.

    points : 3m floats, metres, y up · counts : n ints, points per curve, root first
    width : m floats (metres) or None · root_uv : 2n floats or None
    guide, ids : n ints, or None
    """

    points: array.array
    counts: array.array
    width: array.array | None = None
    root_uv: array.array | None = None
    guide: array.array | None = None
    ids: array.array | None = None

    @property
    def count(self) -> int:
        return len(self.counts)

    def attribute_names(self) -> list[str]:
        names = [
            name
            for name, value in (
                ("groom_width", self.width),
                ("groom_root_uv", self.root_uv),
                ("groom_guide", self.guide),
                ("groom_id", self.ids),
            )
            if value is not None
        ]
        return names + ["groom_version_major", "groom_version_minor"]


def _y_up(matrix) -> tuple[list[list[float]], list[float]]:
    """Blender's z-up world matrix (4×4 rows) → (A, b): y-up point = A·local + b."""
    rows = [[float(matrix[i][j]) for j in range(4)] for i in range(3)]
    turn = (rows[0], rows[2], [-v for v in rows[1]])  # (x, y, z) → (x, z, −y)
    return [r[:3] for r in turn], [r[3] for r in turn]


def from_object(obj, depsgraph=None) -> tuple[Groom, list[str]]:
    """A Curves object → (Groom, names of attributes left out because their domain, type
    or size does not fit). Points are the object's world coordinates turned y up, as
    Blender's exporter writes them: for hair where the add-on put it (turned +90° about
    x) exactly the local coordinates, the service's metres and frame. Widths: groom_width,
    else 2 × radius; scaled with the object."""
    ev = obj.evaluated_get(depsgraph) if depsgraph is not None else obj
    data = ev.data
    n, m = len(data.curves), len(data.points)
    if n == 0:
        raise ValueError(f"{obj.name} has no curves")
    offsets = array.array("i", [0]) * (n + 1)
    data.curve_offset_data.foreach_get("value", offsets)
    counts = array.array("i", (offsets[i + 1] - offsets[i] for i in range(n)))
    points = array.array("f", [0.0]) * (3 * m)
    data.position_data.foreach_get("vector", points)
    a, b = _y_up(ev.matrix_world)
    identity = all(
        abs(a[i][j] - (i == j)) < 1e-6 and abs(b[i]) < 1e-9 for i in range(3) for j in range(3)
    )
    if not identity:  # moved, turned or scaled by the artist: transform every point
        xs, ys, zs = points[0::3], points[1::3], points[2::3]
        for k in range(3):
            (r0, r1, r2), t = a[k], b[k]
            points[k::3] = array.array(
                "f", (r0 * x + r1 * y + r2 * z + t for x, y, z in zip(xs, ys, zs, strict=True))
            )
    det = (
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    )
    scale = 1.0 if identity else abs(det) ** (1.0 / 3.0)
    skipped: list[str] = []

    def read(name, domain, data_type, field, width, code):
        attribute = data.attributes.get(name)
        if attribute is None:
            return None
        size = n if domain == "CURVE" else m
        if (
            attribute.domain != domain
            or attribute.data_type != data_type
            or len(attribute.data) != size
        ):
            skipped.append(f"{name} ({attribute.domain}, {attribute.data_type})")
            return None
        values = array.array(code, [0]) * (size * width)
        attribute.data.foreach_get(field, values)
        return values

    width = read("groom_width", "POINT", "FLOAT", "value", 1, "f")
    if width is None:
        radius = read("radius", "POINT", "FLOAT", "value", 1, "f")
        width = None if radius is None else array.array("f", (2 * r for r in radius))
    if width is not None and scale != 1.0:
        width = array.array("f", (w * scale for w in width))
    groom = Groom(
        points,
        counts,
        width,
        read("groom_root_uv", "CURVE", "FLOAT2", "vector", 2, "f"),
        read("groom_guide", "CURVE", "INT", "value", 1, "i"),
        read("groom_id", "CURVE", "INT", "value", 1, "i"),
    )
    return groom, skipped


def _filled(imath, kind: str, values: array.array, extent: int = 1):
    """A PyImath array of `kind` (Float, Int, Short, V2f, V3f) holding `values` (flat),
    copied through PyImath's buffers where it has them."""
    count = len(values) // extent
    if extent == 1:
        out = getattr(imath, f"{kind}Array")(count)
        try:
            view = memoryview(out)
            ok = view.format == values.typecode and view.ndim == 1
        except TypeError:  # no buffer (ShortArray)
            ok = False
        if ok:
            view[:] = values
        else:
            for i, value in enumerate(values):
                out[i] = value
        return out
    out = getattr(imath, f"{kind}Array")(count)
    for k, axis in enumerate("xyz"[:extent]):
        getattr(out, axis)[:] = _filled(imath, "Float", array.array("f", values[k::extent]))
    return out


def write(path: str, groom: Groom, lib: tuple, name: str = "hair", tool: str = "HairNet") -> None:
    """The groom as an Ogawa Alembic archive at `path` (replaced)."""
    Abc, AbcGeom, imath = lib
    scope = AbcGeom.GeometryScope
    name = "".join(c if c.isalnum() or c == "_" else "_" for c in name) or "hair"
    archive = Abc.CreateArchiveWithInfo(
        path, tool, "hair groom for Unreal Engine: metres, y up (Rotation X 90, Scale 100)"
    )
    xform = AbcGeom.OXform(archive.getTop(), name)
    xform.getSchema().set(AbcGeom.XformSample())
    curves = AbcGeom.OCurves(xform, name + "_curves")
    schema = curves.getSchema()
    widths = AbcGeom.OFloatGeomParamSample()
    if groom.width is not None:
        widths = AbcGeom.OFloatGeomParamSample(
            _filled(imath, "Float", groom.width), scope.kVertexScope
        )
    schema.set(
        AbcGeom.OCurvesSchemaSample(
            _filled(imath, "V3f", groom.points, 3),
            _filled(imath, "Int", groom.counts),
            AbcGeom.CurveType.kLinear,
            AbcGeom.CurvePeriodicity.kNonPeriodic,
            widths,
            AbcGeom.OV2fGeomParamSample(),
            AbcGeom.ON3fGeomParamSample(),
            AbcGeom.BasisType.kNoBasis,
        )
    )
    arb = schema.getArbGeomParams()

    def param(arb, kind, attr, values, where, extent=1, prop_kind=None):
        prop_kind = prop_kind or kind
        prop = getattr(AbcGeom, f"O{prop_kind}GeomParam")(arb, attr, False, where, 1)
        sample = getattr(AbcGeom, f"O{prop_kind}GeomParamSample")
        prop.set(sample(_filled(imath, kind, values, extent), where))

    if groom.width is not None:
        param(arb, "Float", "groom_width", groom.width, scope.kVertexScope)
    if groom.root_uv is not None:
        param(arb, "V2f", "groom_root_uv", groom.root_uv, scope.kUniformScope, 2)
    if groom.guide is not None:
        param(arb, "Int", "groom_guide", groom.guide, scope.kUniformScope, prop_kind="Int32")
    if groom.ids is not None:
        param(arb, "Int", "groom_id", groom.ids, scope.kUniformScope, prop_kind="Int32")
    for suffix, value in zip(("major", "minor"), GROOM_VERSION, strict=True):
        version = array.array("h", [value])
        param(arb, "Short", f"groom_version_{suffix}", version, scope.kConstantScope, 1, "Int16")
    # the archive is written out when its objects go: children first
    del arb, schema, curves, xform, archive


@dataclass
class Read:
    """What `read_back` found: curves and points of every Curves object; the geometry
    parameters of the first, name → (scope: con/uni/vtx, values as a list; a vector
    parameter's values as tuples)."""

    curves: int
    points: int
    params: dict
    positions: list  # the first Curves object's points, flat


def _values(values) -> list:
    try:
        view = memoryview(values)
    except TypeError:  # no buffer (ShortArray)
        return [values[i] for i in range(len(values))]
    if view.ndim == 1:
        return view.tolist()
    axes = (memoryview(getattr(values, a)).tolist() for a in "xyz"[: view.shape[1]])
    return list(zip(*axes, strict=True))


def read_back(path: str, lib: tuple) -> Read:
    """An Alembic archive's curves, read with the library (any writer's)."""
    Abc, AbcGeom, _ = lib
    archive = Abc.IArchive(path)
    found: list = []

    def walk(obj):
        for i in range(obj.getNumChildren()):
            child = obj.getChild(i)
            if AbcGeom.ICurves.matches(child.getHeader()):
                found.append(AbcGeom.ICurves(child, Abc.WrapExistingFlag.kWrapExisting))
            walk(child)

    walk(archive.getTop())
    curves = points = 0
    params: dict = {}
    positions: list = []
    for k, obj in enumerate(found):
        sample = obj.getSchema().getValue()
        curves += len(sample.getCurvesNumVertices())
        points += len(sample.getPositions())
        if k:
            continue
        positions = [c for v in _values(sample.getPositions()) for c in v]
        arb = obj.getSchema().getArbGeomParams()
        for i in range(arb.getNumProperties() if arb.valid() else 0):
            header = arb.getPropertyHeader(i)
            meta = dict(
                kv.split("=", 1) for kv in header.getMetaData().serialize().split(";") if "=" in kv
            )
            values = None
            if header.isArray():  # indexed params are compounds; `write` makes none
                values = _values(Abc.IArrayProperty(arb, header.getName()).getValue())
            params[header.getName()] = (meta.get("geoScope", ""), values)
    return Read(curves, points, params, positions)
