"""Network output → answer payload: the fitting stage, the paper §3.4 reconstruction, then
the file (`answers.strand_files.export`) or the JSON strands, in one worker-thread hop."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hairnet.camera import View

from ..answers.debug_images import strand_pngs
from ..answers.json_body import strands_json
from ..answers.strand_files import export
from ..inference.strand_jobs import StrandOutput
from ..reconstruct import fit as fitting
from ..reconstruct.density import StrandGrid
from ..reconstruct.refine import absolute, reconstruct
from ..reconstruct.region import Region
from ..runtime import Runtime
from .prepare import Prepared


@dataclass(frozen=True)
class FitTarget:
    """What the fitting stage fits to: image (3, 256, 256) SPEC §5 input and its view;
    region : `Region.of(image)` when computed ahead (`prepare.fit_ahead`), else None;
    photo : the input was a photo (its view the head pose), which `fit_retrace` may trace
    twice."""

    image: np.ndarray
    view: View
    region: Region | None = None
    photo: bool = False

    @classmethod
    def of(cls, prepared: Prepared) -> FitTarget:
        """The target of a prepared input that has a view."""
        assert prepared.view is not None
        return cls(prepared.image, prepared.view, prepared.region, prepared.view_source == "pose")


def fit_change(
    runtime: Runtime, out: StrandOutput, grid: StrandGrid, target: FitTarget
) -> fitting.Change:
    """The fitting stage (`service.reconstruct.fit`) on the network's absolute strands,
    its loops over the guides cut over the refinement pool's threads (a thread a core)."""
    params = runtime.fit_params_for(target.photo)
    plan = fitting.guide_cache(grid.height, grid.width, grid.cells, params)
    guides = absolute(out.positions, grid.roots, out.cells, plan.strands)
    pools = runtime.pools
    return fitting.change(
        plan, guides, target.image, target.view, runtime.model.bust, params, target.region,
        parts=pools.refine_threads if pools is not None else 1,
        pool=pools.refine if pools is not None else None,
    )  # fmt: skip


def finish(
    runtime: Runtime,
    out: StrandOutput,
    grid: StrandGrid,
    refine: bool,
    change: fitting.Change | None = None,
) -> np.ndarray:
    """Network output → final strands (n, 100, 3) float32 metres (paper §3.4), moved by
    the fitting stage's change first when one is given."""
    shift = None if change is None else change.as_shift()
    pools = runtime.pools
    return reconstruct(
        out.positions,
        out.curvature_map,
        grid.roots,
        runtime.model.bust,
        runtime.params,
        refine=refine,
        phase_seed=grid.cells,
        threads=pools.refine_threads if pools is not None else 1,
        cells=out.cells,
        shift=shift,
        pool=pools.refine if pools is not None else None,
    )


@dataclass
class Delivered:
    """One hairstyle's strands as the answer carries them, and the two stages' seconds.

    payload : file bytes (binary formats), or `strands_json`'s value (format json)
    """

    payload: object
    reconstruct_s: float
    export_s: float
    fit_s: float = 0.0
    pngs: dict[str, bytes] | None = None


def deliver(
    runtime: Runtime,
    out: StrandOutput,
    grid: StrandGrid,
    refine: bool,
    fmt: str,
    bust: bool,
    target: FitTarget | None = None,
    prepared: Prepared | None = None,
) -> Delivered:
    """Network output → answer payload: the fitting stage (with a `target`), `finish`,
    then `export` or `strands_json`, in one worker-thread hop (runs in one; each hop
    costs the event loop and a thread wake-up). With a `prepared` that asked for debug
    images and has a view, the strands are drawn over the input (and the photo)."""
    t0 = time.perf_counter()
    change = fit_change(runtime, out, grid, target) if target is not None else None
    t1 = time.perf_counter()
    hair = finish(runtime, out, grid, refine, change)
    t2 = time.perf_counter()
    if fmt == "json":
        payload = strands_json(hair)
    else:
        payload = export(runtime, fmt, hair, out.latent, grid, bust)
    pngs = None
    if prepared is not None and prepared.debug is not None and prepared.view is not None:
        pngs = strand_pngs(hair, prepared)
    return Delivered(payload, t2 - t1, time.perf_counter() - t2, t1 - t0, pngs)
