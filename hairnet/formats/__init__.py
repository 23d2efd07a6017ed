"""Strand file formats: one module per format, plus a registry the HTTP API serves from.

| name | module | extension | media type | holds |
|---|---|---|---|---|
| npz | `arrays` | .npz | application/x-npz | `strands` (n, p, 3) float32 (+ extra arrays) |
| glb | `gltf` | .glb | model/gltf-binary | indexed LINES + optional bust mesh |
| data | `usc_data` | .data | application/octet-stream | USC-HairSalon strands |
| hair | `cem_hair` | .hair | application/octet-stream | Cem Yuksel hair file |
| usd | `usd` | .usdc | application/octet-stream | UsdGeom.BasisCurves, USD crate |

USD's media type: IANA registers only `model/vnd.usda` (text) and `model/vnd.usdz+zip`
(package); binary crate (`.usdc`) has no registered type, and `model/vnd.usd` is not
registered, so the service sends crate as `application/octet-stream` (with the `.usdc`
file name telling tools what it is). JSON is produced by the API itself (the same nested
lists, 0.1 mm, as `arrays.to_json` makes).

Every format's `dumps(strands, **options) -> bytes` takes `strands` (n, p, 3) float32 in
metres, SPEC §1 frame; every `loads(data) -> strands` gives them back, as (n, p, 3) or a
list of (p_i, 3) float32 arrays for the formats that allow varying lengths. Importing
this package is cheap: only numpy is imported until a USD function runs.

Each `Format` names, in `options`, the keyword options its `dumps` takes from a
reconstruction beyond the strands (the service supplies them by name, never by format):

| option | value |
|---|---|
| `roots` | (n, 3) float32 metres, each strand's root |
| `latent` | (D,) float32, the hairstyle's latent code |
| `bust_mesh` | the bust as a triangle mesh (`Bust.mesh`), or None when not asked for |
| `groom` | `groom.Groom`: root (u, v), guide flags, widths |
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import arrays, cem_hair, gltf, usc_data, usd

__all__ = ["FORMATS", "Format", "arrays", "cem_hair", "gltf", "usc_data", "usd"]


@dataclass(frozen=True)
class Format:
    """One downloadable strand format.

    name : registry key, as used in the API (`?format=glb`)
    media_type : HTTP Content-Type
    extension : file name extension, without the dot
    dumps : (strands (n, p, 3) float32 metres, **options) -> bytes
    loads : bytes -> strands ((n, p, 3) float32, or a list of (p_i, 3) float32)
    description : one line for API docs
    options : keyword options of `dumps` a reconstruction supplies (module doc's table)
    """

    name: str
    media_type: str
    extension: str
    dumps: Callable[..., bytes]
    loads: Callable[[bytes], np.ndarray | list[np.ndarray]]
    description: str
    options: tuple[str, ...] = ()

    @property
    def filename(self) -> str:
        """Default download name, e.g. `hair.glb`."""
        return f"hair.{self.extension}"


def _npz_strands(data: bytes) -> np.ndarray:
    return arrays.loads_npz(data)["strands"]


FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        Format(
            "npz",
            "application/x-npz",
            "npz",
            arrays.dumps_npz,
            _npz_strands,
            "NumPy archive: strands (n, p, 3) float32 metres, plus roots/latent if given",
            ("roots", "latent"),
        ),
        Format(
            "glb",
            "model/gltf-binary",
            "glb",
            gltf.dumps,
            gltf.loads,
            "glTF 2.0 binary: one indexed LINES primitive, optional bust mesh",
            ("bust_mesh", "groom"),
        ),
        Format(
            "data",
            "application/octet-stream",
            "data",
            usc_data.dumps,
            usc_data.loads,
            "USC-HairSalon .data strands",
        ),
        Format(
            "hair",
            "application/octet-stream",
            "hair",
            cem_hair.dumps,
            cem_hair.loads,
            "Cem Yuksel .hair strands",
        ),
        Format(
            "usd",
            "application/octet-stream",
            "usdc",
            usd.dumps,
            usd.loads,
            "OpenUSD crate: UsdGeom.BasisCurves (linear, tapered widths)",
            ("bust_mesh", "groom"),
        ),
    )
}
