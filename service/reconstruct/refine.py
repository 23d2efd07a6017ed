"""From network output to final strands (paper §3.4).

1. absolute positions: root + predicted offset (SPEC §3); the root is where the scalp
   table puts it, whatever the network predicted for point 0;
2. Gaussian smoothing along each strand (`hairnet.strands.smooth`: point-reflected ends,
   root pinned), which removes the network's noise;
3. curvature-guided detail: where the predicted curvature exceeds the smoothed strand's
   own (SPEC §3 curvature) by more than a threshold, a helical offset is added in the
   strand's rotation-minimising frame (`hairnet.strands.parallel_frames`). A helix of
   radius r whose angle advances dθ between consecutive points adds
   |2p_i − p_{i−1} − p_{i+1}| ≈ 2 r (1 − cos dθ) of curvature, so the radius that restores
   an excess e is e / (2 (1 − cos dθ)), with dθ = 2π·(segment length)/period (at most π/2:
   a curl spans four points or more), capped at `curl_max_radius` (curls of SPEC §8: up
   to about 3 cm). The radius is blurred along the strand (σ = 2 points) and faded in by a
   smoothstep over the first tenth, so roots stay put and curls start smoothly; each
   strand's phase comes from its seed (its scalp cell), so neighbours do not curl in step;
4. push-out: every point but the root that lies inside the bust (grown by a margin) is
   moved onto that surface (`Bust.push_out`'s rule), so no output point is inside the body.

Steps 2–3 are the optional "refinement"; 1 and 4 always run. The loop is compiled
(service/reconstruct/refine_kernels.py), several times faster than the numpy version it
replaced, and large strand counts are split over threads (docs/BENCHMARKS.md, "Figures
moved out of the code").
"""

from __future__ import annotations

import math
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from hairnet.bust import Bust
from hairnet.collide import colliders

from . import refine_kernels as kernels
from .parts import in_parts

# Float32 output of a point placed exactly on the grown surface can round to just inside
# it; 2 µm more than asked (float32 resolves ~0.1 µm at 2 m) keeps every point outside.
ROUNDING_MARGIN = 2e-6
MIN_STRANDS_PER_THREAD = 4096  # below this a second thread costs more than it saves

_NO_SHIFT_CELLS = np.zeros((0, 4), np.int64)
_NO_SHIFT_WEIGHTS = np.zeros((0, 4), np.float32)
_NO_SHIFT_GRID = np.zeros((1, 1, 3), np.float32)


@dataclass(frozen=True)
class RefineParams:
    """smooth_sigma : points; curl_* and push_out_margin : metres."""

    smooth_sigma: float = 1.5
    curl_threshold: float = 0.0005
    curl_period: float = 0.02
    curl_max_radius: float = 0.03
    push_out_margin: float = 0.001


def gaussian_weights(sigma: float, points: int) -> np.ndarray:
    """(2r + 1,) float64 normalised Gaussian, r = ceil(3σ) but at most points − 1; [1] for σ ≤ 0."""
    if sigma <= 0 or points < 2:
        return np.ones(1)
    r = min(int(math.ceil(3 * sigma)), points - 1)
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    return k / k.sum()


def refine_with_radius(
    offsets: np.ndarray,
    curvatures: np.ndarray,
    roots: np.ndarray,
    bust: Bust,
    params: RefineParams,
    refine: bool = True,
    phase_seed: np.ndarray | None = None,
    threads: int = 1,
    cells: np.ndarray | None = None,
    keep_radius: bool = True,
    shift: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    pool: Executor | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Network output → final strands, and the curl radius added at every point.

    offsets : (n, p, 3) float, metres from the root; or, with `cells`, the strand
        decoder's own layout (3p, M) float32, row 3j + axis for point j (no gather copy)
    curvatures : (n, p) float, metres; or, with `cells`, (p, M) float32
    roots : (n, 3) float, metres
    phase_seed : (n,) int ≥ 0 per-strand curl phase seed (default: the strand index)
    threads : slices of at least 4,096 strands run side by side in up to this many threads
        of `pool` (the service's `Pools.refine`; None: a pool made for this call)
    cells : (n,) int, the column of each strand in the decoder layout
    keep_radius : False: radius comes back empty, (0, p) (`reconstruct` needs none)
    shift : (cells (n, 4) int64, weights (n, 4) float32, grid (G, p, 3) float32 metres):
        strand i's absolute points move by the sum over k of weights[i, k] ·
        grid[cells[i, k]] before refinement (cells −1: no term), the fitting stage's
        change (`service.reconstruct.fit.Change.as_shift`); None: no strand moves
    returns : strands (n, p, 3) float32 metres, SPEC frame, no point but the root inside
        the bust; radius (n, p) float32 metres (0 where no curl was added)
    """
    roots = np.ascontiguousarray(roots, np.float32)
    n = len(roots)
    if cells is None:  # (n, p, 3) → the decoder layout, strand i in column i
        p = np.shape(offsets)[1]
        positions = np.ascontiguousarray(np.reshape(offsets, (n, 3 * p)).T, np.float32)
        curvatures = np.ascontiguousarray(np.reshape(curvatures, (n, p)).T, np.float32)
        cells = np.arange(n)
    else:
        positions = np.ascontiguousarray(offsets, np.float32)
        curvatures = np.ascontiguousarray(curvatures, np.float32)
    p = curvatures.shape[0]
    cells = np.ascontiguousarray(cells, np.int64)
    seeds = np.arange(n) if phase_seed is None else np.asarray(phase_seed)
    seeds = np.ascontiguousarray(seeds, np.int64)
    out = np.empty((n, p, 3), np.float32)
    radius = np.empty((n if keep_radius else 0, p), np.float32)
    smooth_w = gaussian_weights(params.smooth_sigma, p)
    blur_w = gaussian_weights(kernels.CURL_BLUR_SIGMA, 1 + 2 * kernels.CURL_BLUR_RADIUS)
    col = colliders(np.ascontiguousarray(bust.ellipsoids, np.float64))
    margin = params.push_out_margin + ROUNDING_MARGIN
    if shift is None:
        shift_cells, shift_weights, shift_grid = _NO_SHIFT_CELLS, _NO_SHIFT_WEIGHTS, _NO_SHIFT_GRID
    else:
        shift_cells = np.ascontiguousarray(shift[0], np.int64)
        shift_weights = np.ascontiguousarray(shift[1], np.float32)
        shift_grid = np.ascontiguousarray(shift[2], np.float32)

    def run(lo: int, hi: int) -> None:
        kernels.refine_strands(
            positions, curvatures, cells[lo:hi], roots[lo:hi], seeds[lo:hi], col, margin,
            smooth_w, blur_w, refine, params.curl_threshold, params.curl_period,
            params.curl_max_radius, out[lo:hi], radius[lo:hi],
            shift_cells[lo:hi], shift_weights[lo:hi], shift_grid,
        )  # fmt: skip

    parts = max(1, min(threads, n // MIN_STRANDS_PER_THREAD))
    in_parts(n, parts, run, pool, own_pool=True)
    return out, radius


def reconstruct(*args, **kwargs) -> np.ndarray:
    """`refine_with_radius` without the radius: the final strands (n, p, 3) float32 metres
    (the same arguments; the curl radius is not kept)."""
    return refine_with_radius(*args, keep_radius=False, **kwargs)[0]


def absolute(
    offsets: np.ndarray, roots: np.ndarray, cells: np.ndarray, which: np.ndarray
) -> np.ndarray:
    """Step 1 alone for some strands: root + offset, the root where the scalp table says.

    offsets : (3p, M) float32, the strand decoder's layout; roots : (n, 3) float
    cells : (n,) int, the column of each strand; which : (m,) int, the strands wanted
    returns : (m, p, 3) float32 metres (what the fitting stage takes)
    """
    which = np.asarray(which, np.int64)
    cols = offsets[:, np.asarray(cells)[which]]  # (3p, m)
    out = np.ascontiguousarray(cols.T.reshape(len(which), -1, 3), np.float32)
    out += np.asarray(roots, np.float32)[which, None, :]
    out[:, 0] = np.asarray(roots, np.float32)[which]
    return out


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernel: the first call takes seconds."""
    one = np.zeros((1, 4, 3), np.float32)
    one[0, :, 1] = -np.arange(4) * 0.01
    reconstruct(one, np.ones((1, 4), np.float32), np.float32([[0, 2, 0]]), Bust(), RefineParams())
