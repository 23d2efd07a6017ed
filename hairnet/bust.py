"""The project's bust (SPEC §1): head, face, neck and torso as a union of ellipsoids.

The bust is *exactly* the union of the four collision ellipsoids of the paper's eq. 3–5,
so that the collision loss, the generator's collision handling, the renderer's z-buffer
and the service's final push-out all agree on one body.

Ellipsoid k is (x_k, y_k, z_k, a_k, b_k, c_k): centre and semi-axes, metres, SPEC world
frame (y up, face toward +z).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# centre (x, y, z) and semi-axes (a, b, c), metres. Fitted by eye to the SPEC's real-scalp
# extents: roots span x ±0.09, y 1.70–1.88, z −0.12–0.10.
DEFAULT_ELLIPSOIDS = {
    "cranium": (0.0, 1.765, -0.008, 0.088, 0.112, 0.112),
    "face": (0.0, 1.690, 0.022, 0.070, 0.098, 0.088),
    "neck": (0.0, 1.560, -0.015, 0.060, 0.110, 0.062),
    "torso": (0.0, 1.285, -0.020, 0.215, 0.220, 0.125),
}


@dataclass(frozen=True)
class Bust:
    """A bust as named ellipsoids.

    names : part names, in order
    ellipsoids : (K, 6) float64: x, y, z, a, b, c in metres
    """

    names: tuple[str, ...] = tuple(DEFAULT_ELLIPSOIDS)
    ellipsoids: np.ndarray = field(
        default_factory=lambda: np.array(list(DEFAULT_ELLIPSOIDS.values()), np.float64)
    )

    @property
    def centres(self) -> np.ndarray:
        """(K, 3) float64, metres."""
        return self.ellipsoids[:, :3]

    @property
    def radii(self) -> np.ndarray:
        """(K, 3) float64, metres."""
        return self.ellipsoids[:, 3:]

    def part(self, name: str) -> np.ndarray:
        """(6,) float64 parameters of one named ellipsoid."""
        return self.ellipsoids[self.names.index(name)]

    # ---------------------------------------------------------------- queries
    def normalized_radius(self, points: np.ndarray) -> np.ndarray:
        """|(p − c_k) / r_k| for every point and ellipsoid: < 1 inside ellipsoid k.

        points : (..., 3) float, metres
        returns : (..., K) float64
        """
        q = (np.asarray(points, np.float64)[..., None, :] - self.centres) / self.radii
        return np.linalg.norm(q, axis=-1)

    def inside(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """True where a point lies inside the bust (grown by `margin` metres, roughly).

        One ellipsoid at a time, so a few million points need no (m, K, 3) temporary.

        points : (..., 3) float, metres
        returns : (...,) bool
        """
        pts = np.asarray(points)
        flat = pts.reshape(-1, 3)
        dtype = flat.dtype if flat.dtype in (np.float32, np.float64) else np.float64
        hit = np.zeros(len(flat), bool)
        scale = 1.0 + margin / self.radii.min(axis=1)
        for k in range(len(self.names)):
            # in the points' own precision: float32 strands need no float64 copy
            q = (flat - self.centres[k].astype(dtype)) / self.radii[k].astype(dtype)
            hit |= np.einsum("ij,ij->i", q, q) < scale[k] ** 2
        return hit.reshape(pts.shape[:-1])

    def push_out(
        self, points: np.ndarray, margin: float | np.ndarray = 0.0, iterations: int = 16
    ) -> np.ndarray:
        """Move points that are inside the bust onto its surface (plus `margin`).

        Each inside point is scaled radially, in the normalised space of the ellipsoid that
        contains it, onto that ellipsoid grown by `margin`. A point moved out of one
        ellipsoid may land in another, so passes repeat over the moved points only, until
        none moves (a few passes; `iterations` caps them). Points outside do not move.

        points : (..., 3) float, metres
        margin : float or (...,) float, metres; a per-point margin layers strands
        returns : (..., 3) float64, metres, none inside the bust
        """
        p = np.array(points, np.float64, copy=True)
        flat = p.reshape(-1, 3)
        m = np.broadcast_to(np.asarray(margin, np.float64), p.shape[:-1]).reshape(-1)
        todo = np.arange(len(flat))
        for _ in range(iterations):
            if len(todo) == 0:
                break
            moved = np.zeros(len(todo), bool)
            whole = len(todo) == len(flat)  # the first pass needs no gather
            for k in range(len(self.names)):
                pts = flat if whole else flat[todo]
                scale = 1.0 + (m if whole else m[todo]) / self.radii[k].min()
                q = (pts - self.centres[k]) / self.radii[k]
                n = np.sqrt(np.einsum("ij,ij->i", q, q))
                hit = n < scale - 1e-12  # a point just placed on this surface stays
                if hit.any():
                    rows = todo[hit]
                    flat[rows] = (
                        self.centres[k]
                        + q[hit] * (scale[hit] / np.maximum(n[hit], 1e-12))[:, None] * self.radii[k]
                    )
                    moved |= hit
            todo = todo[moved]
        return p

    def surface_normal(self, points: np.ndarray, part: str) -> np.ndarray:
        """Outward unit normal of one ellipsoid at (or near) the given points.

        points : (..., 3) float, metres
        returns : (..., 3) float64
        """
        e = self.part(part)
        g = (np.asarray(points, np.float64) - e[:3]) / e[3:] ** 2
        return g / np.linalg.norm(g, axis=-1, keepdims=True)

    def raycast(self, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hit of rays with the bust.

        origin : (3,) float, metres (outside the bust)
        directions : (..., 3) float, unit length
        returns : t (...,) float64, distance to the first hit (inf on a miss);
                  part (...,) int, index of the ellipsoid hit (−1 on a miss)
        """
        d = np.asarray(directions, np.float64)
        best = np.full(d.shape[:-1], np.inf)
        part = np.full(d.shape[:-1], -1, np.int64)
        for k in range(len(self.names)):
            o = (np.asarray(origin, np.float64) - self.centres[k]) / self.radii[k]
            dk = d / self.radii[k]
            a = np.einsum("...i,...i->...", dk, dk)
            b = dk @ o
            c = o @ o - 1.0
            disc = b * b - a * c
            with np.errstate(invalid="ignore"):
                t = (-b - np.sqrt(disc)) / a
            hit = (disc > 0) & (t > 0) & (t < best)
            best = np.where(hit, t, best)
            part = np.where(hit, k, part)
        return best, part

    # ---------------------------------------------------------------- export
    def mesh(self, subdivisions: int = 3):
        """The bust as one triangle mesh (the ellipsoids' surfaces, overlapping).

        returns : trimesh.Trimesh, metres, SPEC frame
        """
        import trimesh  # only the exporters need it

        parts = []
        for e in self.ellipsoids:
            sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
            sphere.vertices = sphere.vertices * e[3:] + e[:3]
            parts.append(sphere)
        return trimesh.util.concatenate(parts)

    def to_json(self) -> dict:
        return {
            "frame": "SPEC §1: y up, face toward +z, metres",
            "ellipsoids": {
                name: dict(zip(("x", "y", "z", "a", "b", "c"), map(float, e), strict=True))
                for name, e in zip(self.names, self.ellipsoids, strict=True)
            },
        }

    @classmethod
    def from_json(cls, data: dict) -> Bust:
        parts = data["ellipsoids"]
        rows = [[parts[n][k] for k in ("x", "y", "z", "a", "b", "c")] for n in parts]
        return cls(tuple(parts), np.array(rows, np.float64))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Bust:
        return cls.from_json(json.loads(Path(path).read_text()))
