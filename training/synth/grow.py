"""Growing strands from a `Style` (SPEC §9): comb, gravity, collisions, clumps, curls.

Every strand starts at its root, leaves along a blend of the scalp normal and the combing
direction, turns toward gravity once it has grown past the style's stiffness, and is
pushed out of the bust at every step, so that hair lies on the head and the shoulders
instead of passing through them. Clumps pull strands toward their clump's mean strand,
more strongly toward the tips; curls and waves are offsets in a rotation-minimising
frame carried along the strand. All strands of a hairstyle grow together, vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hairnet.bust import Bust
from hairnet.model_folder import GRID, POINTS
from hairnet.scalp import cell_centres, roots_at

from . import kernels
from .styles import DRAPE_FRONT, DRAPE_SHOULDER, DRAPE_SPLIT, Style

STEPS = 99  # growth steps per strand (100 points), resampled evenly at the end
DENSE = 10_000  # render strands per hairstyle, besides the grid strands
EX, EY, EZ = np.eye(3)


@dataclass
class Hairstyle:
    """One generated hairstyle.

    strands : (n, 100, 3) float32, metres: dense hair for rendering (grid strands excluded)
    grid : (32, 32, 100, 3) float32, metres: the training target, one strand per scalp
           cell; masked-off cells hold their root repeated (zero offsets)
    mask : (32, 32) bool, valid scalp cells
    roots_uv : (n, 2) float32, scalp (u, v) of the dense strands
    style : the parameters it was grown from (None for blends of two styles)
    class_id : index into styles.CLASSES
    """

    strands: np.ndarray
    grid: np.ndarray
    mask: np.ndarray
    roots_uv: np.ndarray
    style: Style | None
    class_id: int

    def render_strands(self) -> np.ndarray:
        """(n + valid cells, 100, 3) float32: everything the renderer draws."""
        return np.concatenate([self.strands, self.grid[self.mask]], axis=0)

    @property
    def longest(self) -> float:
        """Arc length of the longest grid strand, metres (curls included)."""
        g = self.grid[self.mask]
        return float(np.linalg.norm(np.diff(g, axis=1), axis=-1).sum(axis=1).max())

    @property
    def longest_centreline(self) -> float:
        """Length of the longest strand before curling (the class length of SPEC §8)."""
        if self.style is not None:
            return self.style.max_length
        return self.longest


def _normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def sample_roots(rng: np.random.Generator, n: int, bust: Bust) -> np.ndarray:
    """(n, 2) float64 scalp (u, v) of valid roots, uniform over the grid square."""
    out = np.empty((0, 2))
    while len(out) < n:
        uv = rng.uniform(0.0, 1.0, size=(2 * n, 2))
        _, _, valid = roots_at(uv[:, 0], uv[:, 1], bust)
        out = np.concatenate([out, uv[valid]])
    return out[:n]


def _lengths(style: Style, roots: np.ndarray, uv: np.ndarray, bang: np.ndarray, rng) -> np.ndarray:
    """(n,) strand lengths, metres: the style's profile over the scalp, with jitter.

    The nape and the front can be shorter; `taper` shortens the sides and the back of
    short cuts toward the hairline, so that the top is the longest part.
    """
    nape = np.clip((1.77 - roots[:, 1]) / 0.08, 0, 1) * (roots[:, 2] < 0)
    front = np.clip((uv[:, 1] - 0.6) / 0.4, 0, 1)
    low = np.clip((1.83 - roots[:, 1]) / 0.12, 0, 1) * (1.0 - 0.7 * front)
    profile = 1.0 - style.nape_short * nape - style.front_short * front - style.taper * low
    length = style.max_length * np.maximum(profile, 0.15) * rng.uniform(0.88, 1.0, len(roots))
    bang_len = style.bang_length * rng.uniform(0.85, 1.0, len(roots))
    length = np.where(bang, np.minimum(length, bang_len), length)
    return np.maximum(length, 0.01)


def _tucked(style: Style, roots: np.ndarray) -> np.ndarray:
    """(n,) bool: the roots at the temples whose strands are tucked behind the ears."""
    if not style.tuck:
        return np.zeros(len(roots), bool)
    return (np.abs(roots[:, 0]) > 0.045) & (roots[:, 1] < 1.80) & (roots[:, 2] > -0.05)


def _comb(style: Style, roots, normals, uv, bang, tucked, in_front) -> np.ndarray:
    """(n, 3) unit combing directions, tangent to the scalp at each root; the strands that
    fall in front keep `drape_comb_back` of the backward combing."""
    side = np.tanh((roots[:, 0] - style.part_x) / 0.008) * style.part_strength
    front = np.clip((uv[:, 1] - 0.6) / 0.4, 0, 1)
    c = (
        style.comb_side * side[:, None] * EX
        - style.comb_back * np.where(in_front, style.drape_comb_back, 1.0)[:, None] * EZ
        + style.comb_forward * front[:, None] * EZ
        - 0.3 * EY
    )
    sweep = style.fringe_side * 0.9 + 0.3 * side * (1.0 - abs(style.fringe_side))
    c_bang = 1.0 * EZ - 0.6 * EY + sweep[:, None] * EX
    c = np.where(bang[:, None], c_bang, c)
    # tucked behind the ear: back over the ear, a little down
    c_tuck = -1.0 * EZ - 0.35 * EY + 0.15 * np.sign(roots[:, 0])[:, None] * EX
    c = np.where(tucked[:, None], c_tuck, c)
    c = c - (c * normals).sum(-1, keepdims=True) * normals
    return _normalize(c + 1e-6 * (-EZ))


def _falls_in_front(style: Style, roots: np.ndarray, tucked: np.ndarray, rng) -> np.ndarray:
    """(n,) bool: the strands that fall in front of the shoulders onto the chest.

    The split between front and back runs along a line of root z (`drape_split`) at the
    sides of the head, so neighbouring strands fall together, as real locks do.
    """
    n = len(roots)
    side = np.where(roots[:, 0] >= 0, 1, -1)
    lateral = np.abs(roots[:, 0]) > 0.025 + 0.01 * rng.uniform(size=n)
    ahead = lateral & (roots[:, 2] > style.drape_split + 0.008 * rng.normal(size=n))
    if style.drape == DRAPE_FRONT:
        front = ahead
    elif style.drape == DRAPE_SPLIT:
        front = ahead & (side == style.drape_side)
    elif style.drape == DRAPE_SHOULDER:
        # all but the nape's lowest strands go round the neck to one shoulder
        front = roots[:, 1] > 1.70 + 0.02 * rng.uniform(size=n)
    else:
        front = np.zeros(n, bool)
    return front & ~tucked


def _gravity(style: Style, roots: np.ndarray, front: np.ndarray) -> np.ndarray:
    """(n, 3) unit directions a strand falls toward once gravity wins: down, and forward
    over the shoulders (`drape_forward`) for the strands that fall in front."""
    side = np.where(roots[:, 0] >= 0, 1, -1)
    # forward enough to clear the shoulder; the torso's push-out lays it on the chest
    z = np.where(front, style.drape_forward, -0.25)[:, None] * EZ
    out = side[:, None] * 0.05 * EX
    if style.drape == DRAPE_SHOULDER:
        out = np.where(front[:, None], style.drape_side * 0.4 * EX, out)
    return _normalize(-EY + z + out)


def grow(
    style: Style,
    uv: np.ndarray,
    rng: np.random.Generator,
    bust: Bust,
    clump_uv: np.ndarray,
) -> np.ndarray:
    """Grow one strand per root.

    uv : (n, 2) float scalp coordinates of the roots
    clump_uv : (k, 2) float scalp coordinates of the clump centres
    returns : (n, 100, 3) float32 strands, metres, none of their points inside the bust
    """
    n = len(uv)
    roots, normals, _ = roots_at(uv[:, 0], uv[:, 1], bust)
    bang = style.bangs & (uv[:, 1] > 0.8) & (np.abs(roots[:, 0]) < 0.06)
    tucked = _tucked(style, roots)
    length = _lengths(style, roots, uv, bang, rng)
    front = _falls_in_front(style, roots, tucked, rng)
    comb = _comb(style, roots, normals, uv, bang, tucked, front)
    fall = _gravity(style, roots, front)
    jitter = _normalize(rng.normal(size=(n, 3))) * style.noise
    stiff = style.stiffness * rng.uniform(0.8, 1.2, n)
    margin = 0.0015 + style.volume * rng.uniform(0, 1, n) ** 0.7

    h = length / STEPS  # (n,) step length, metres
    rate = 1.0 - np.exp(-h / style.bend)
    d0 = _normalize(style.lift * normals + (1 - style.lift) * comb)
    path = kernels.integrate(
        roots, d0, comb, fall, jitter, h, stiff, rate, margin, bust.ellipsoids, STEPS
    )
    clump = _nearest_clump(uv, clump_uv)
    path = _clump(style, path, clump, len(clump_uv))
    if style.curl_kind:
        path = _curl(style, path, length, clump, len(clump_uv), rng)
        if style.curls_take_length:
            path = _cut_at_arc(path, length)
    strands = kernels.resample(path, POINTS)
    return finish(strands, bust)


def _nearest_clump(uv: np.ndarray, clump_uv: np.ndarray) -> np.ndarray:
    """(n,) int index of the nearest clump centre in scalp (u, v); zeros without clumps."""
    if len(clump_uv) == 0:
        return np.zeros(len(uv), np.int64)
    d2 = (uv[:, None, 0] - clump_uv[None, :, 0]) ** 2 + (uv[:, None, 1] - clump_uv[None, :, 1]) ** 2
    return d2.argmin(axis=1)


def _clump(style: Style, path: np.ndarray, c: np.ndarray, k: int) -> np.ndarray:
    """Pull strands toward their clump's mean strand, more strongly toward the tips.

    c : (n,) int clump of each strand; k : number of clumps
    """
    if style.clump_strength <= 0 or k == 0:
        return path
    pull = style.clump_strength * np.linspace(0.0, 1.0, path.shape[1]) ** 1.5  # (m,)
    return kernels.clump(path, c, k, pull)  # `finish` pushes it out


def _curl(style: Style, path, length, c: np.ndarray, k: int, rng) -> np.ndarray:
    """Add waves (planar) or curls (helix) in a rotation-minimising frame."""
    n, m, _ = path.shape
    arc = np.linspace(0.0, 1.0, m)[None, :] * length[:, None]  # (n, m) metres
    phase = rng.uniform(0, 2 * np.pi, max(k, 1))[c] + rng.normal(0, 0.4, n)
    period = style.curl_period * rng.uniform(0.85, 1.15, n)
    radius = style.curl_radius * rng.uniform(0.7, 1.3, n)
    ramp = _smoothstep((arc - style.curl_start) / 0.03) * (0.7 + 0.6 * arc / length[:, None])
    theta = 2 * np.pi * arc / period[:, None] + phase[:, None]
    return kernels.curl(path, theta, radius[:, None] * ramp, style.curl_kind == 2)


def _cut_at_arc(path: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Each curled strand cut where its arc length reaches its own `length`: the curls
    spent part of the strand, which now ends nearer the root than the path it curls about.

    path : (n, m, 3) float64, metres; length : (n,) metres
    returns : (n, m, 3) float64; the points past the cut sit on the cut point (zero-length
        segments, which the arc-length resampling skips)
    """
    seg = np.linalg.norm(np.diff(path, axis=1), axis=-1)  # (n, m-1)
    cum = np.concatenate([np.zeros((len(path), 1)), np.cumsum(seg, axis=1)], axis=1)
    cut = np.minimum(length, cum[:, -1])  # (n,)
    # the segment the cut falls in: the last point at or before it, and the next one
    j = np.clip((cum <= cut[:, None]).sum(axis=1) - 1, 0, path.shape[1] - 2)
    rows = np.arange(len(path))
    w = (cut - cum[rows, j]) / np.maximum(seg[rows, j], 1e-12)
    end = path[rows, j] + np.clip(w, 0.0, 1.0)[:, None] * (path[rows, j + 1] - path[rows, j])
    past = cum > cut[:, None]  # (n, m)
    return np.where(past[..., None], end[:, None, :], path)


def finish(strands: np.ndarray, bust: Bust) -> np.ndarray:
    """Push every point out of the bust for good and return float32 strands.

    The margin is 0.8 mm so that the float32 rounding cannot put a point back inside.
    """
    out = np.ascontiguousarray(strands, np.float64).reshape(-1, 3)
    kernels.push_out(out, bust.ellipsoids, 0.0008, 10)
    return out.reshape(strands.shape).astype(np.float32)


def generate(
    style: Style,
    rng: np.random.Generator,
    bust: Bust | None = None,
    dense: int = DENSE,
    dense_uv: np.ndarray | None = None,
) -> Hairstyle:
    """A full hairstyle: `dense` render strands plus the 32×32 grid strands.

    dense_uv : (dense, 2) float, optional fixed render roots (two hairstyles grown on the
        same roots can be blended strand by strand)
    """
    bust = bust or Bust()
    uu, vv = cell_centres(GRID, GRID)
    _, _, mask = roots_at(uu, vv, bust)
    grid_uv = np.stack([uu[mask], vv[mask]], axis=1)
    if dense_uv is None:
        dense_uv = sample_roots(rng, dense, bust)
    dense = len(dense_uv)
    clump_uv = sample_roots(rng, style.clumps, bust)
    uv = np.concatenate([dense_uv, grid_uv])
    strands = grow(style, uv, rng, bust, clump_uv)
    grid_roots, _, _ = roots_at(uu, vv, bust)
    grid = np.repeat(grid_roots[:, :, None, :], POINTS, axis=2).astype(np.float32)
    grid[mask] = strands[dense:]
    return Hairstyle(
        strands=strands[:dense],
        grid=grid,
        mask=mask,
        roots_uv=dense_uv.astype(np.float32),
        style=style,
        class_id=style.class_id,
    )
