"""One batch of model work: encoder, decoder, feature upsampling, strand decoder.

A job is an orientation image or a latent code, plus the strand grid it wants decoded
(none for "encode only", which /interpolate uses for image inputs), and whether the view
head should read the image's view from its code. Jobs of one batch share each graph run:
all images go through the encoder together, all latents through the decoder together,
and jobs asking for the same grid through the strand decoder together (in chunks that
bound the upsampled features to about 128 MB). A job with `mirror_average` also sends its
image's mirror image through the encoder and the decoder in those runs, and its answer is
averaged with that one's (`mirror_average`).
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from hairnet import orientation
from hairnet.camera import View
from hairnet.model_folder import POINTS

from ..reconstruct.density import StrandGrid, upsample
from . import mirror_average
from .model import HairNetModel

FEATURE_BUDGET = 32 * 1024 * 1024  # floats of upsampled features per strand-decoder call


@dataclass(frozen=True)
class StrandJob:
    """image : (3, 256, 256) float32 in [0, 1], or None; latent : (D,) float32, or None;
    grid : cells to decode, or None to stop after the encoder; read_view : the image's
    view is read from its code by the model's view head (`view_head`), when it has one;
    mirror_average : the strands are averaged with those of the mirror image's code,
    mirrored back (`mirror_average`): an image job encodes its mirror image too, a latent
    job needs `mirror_latent` (a job with neither is decoded as it is); the latent and
    the view stay the image's own."""

    image: np.ndarray | None = None
    latent: np.ndarray | None = None
    grid: StrandGrid | None = None
    read_view: bool = False
    mirror_average: bool = False
    mirror_latent: np.ndarray | None = None


@dataclass
class StrandOutput:
    """One job's results, the strands in the strand decoder's own layout (no gather copy).

    latent : (D,) float32
    mirror_latent : (D,) float32, the mirror image's code (mirror-averaged jobs), else None
    positions : (300, H·W) float32 metres from the root; row 3j + axis holds point j
    curvature_map : (100, H·W) float32 metres
    cells : (n,) int64, the columns of the requested strands (the grid's cells)
    view : the image's view read by the view head (jobs with `read_view`), else None
    timings : stage → seconds of the shared runs
    """

    latent: np.ndarray
    mirror_latent: np.ndarray | None = None
    positions: np.ndarray | None = None
    curvature_map: np.ndarray | None = None
    cells: np.ndarray | None = None
    view: View | None = None
    timings: dict[str, float] = field(default_factory=dict)
    batch_size: int = 1


def run_batch(model: HairNetModel, jobs: list[StrandJob]) -> list[StrandOutput]:
    """Run a batch of jobs through the graphs they need; results in the jobs' order.

    A batch that runs while no other does uses the model's `wide` sessions (every core;
    the choice: `service.inference.model.runs_wide`).
    """
    with model.alone() as alone:
        return _run(model, jobs, alone)


def _codes(
    model: HairNetModel, jobs: list[StrandJob], alone: bool, timings: dict[str, float]
) -> tuple[np.ndarray, list[int], np.ndarray]:
    """Every job's code, and the mirror codes of the mirror-averaged jobs: encoded from the
    mirror image (in the images' encoder run) or given.

    returns : z (N, D) float32; mirrored : the indices of those jobs; z_mirror
        (len(mirrored), D) float32
    """
    d = model.info.latent_dim
    z = np.empty((len(jobs), d), np.float32)
    mirrored = [
        i for i, j in enumerate(jobs)
        if j.mirror_average and (j.image is not None or j.mirror_latent is not None)
    ]  # fmt: skip
    z_mirror = np.empty((len(mirrored), d), np.float32)
    to_encode: list[tuple[np.ndarray, int, np.ndarray]] = []  # (codes, row, image)
    for i, j in enumerate(jobs):
        if j.image is not None:
            to_encode.append((z, i, j.image))
        elif j.latent is not None:
            z[i] = j.latent
        else:
            raise ValueError("a job needs an image or a latent code")
    for k, i in enumerate(mirrored):
        if jobs[i].image is not None:
            to_encode.append((z_mirror, k, orientation.mirror(jobs[i].image)))
        else:
            z_mirror[k] = jobs[i].mirror_latent
    if to_encode:
        t0 = time.perf_counter()
        codes = model.encode(np.stack([image for _, _, image in to_encode]), alone)
        for (target, row, _), code in zip(to_encode, codes, strict=True):
            target[row] = code
        timings["encoder"] += time.perf_counter() - t0
    return z, mirrored, z_mirror


def _run(model: HairNetModel, jobs: list[StrandJob], alone: bool) -> list[StrandOutput]:
    timings: dict[str, float] = defaultdict(float)
    z, mirrored, z_mirror = _codes(model, jobs, alone, timings)
    outputs = [StrandOutput(latent=z[i].copy(), batch_size=len(jobs)) for i in range(len(jobs))]
    for k, i in enumerate(mirrored):
        outputs[i].mirror_latent = z_mirror[k].copy()
    decoded = [k for k, i in enumerate(mirrored) if jobs[i].grid is not None]
    mirrored, z_mirror = [mirrored[k] for k in decoded], z_mirror[decoded]
    if model.view_head is not None and any(j.read_view for j in jobs):
        t0 = time.perf_counter()  # µs a job, here rather than in a thread hop of its own
        for i, j in enumerate(jobs):
            if j.read_view and j.image is not None:
                outputs[i].view = model.view_head(z[i], j.image)
        timings["view"] += time.perf_counter() - t0
    to_decode = [i for i, j in enumerate(jobs) if j.grid is not None]
    if to_decode:
        t0 = time.perf_counter()
        features = model.decode(np.concatenate([z[to_decode], z_mirror]), alone)
        features, mirror_features = features[: len(to_decode)], features[len(to_decode) :]
        timings["decoder"] += time.perf_counter() - t0  # features: (M, C, 32, 32)
        row = {i: k for k, i in enumerate(to_decode)}
        groups: dict[tuple[int, int], list[int]] = defaultdict(list)
        for i in to_decode:
            groups[(jobs[i].grid.height, jobs[i].grid.width)].append(i)
        c = features.shape[1]
        for (h, w), members in groups.items():
            per_call = max(1, FEATURE_BUDGET // (c * h * w))
            for start in range(0, len(members), per_call):
                chunk = members[start : start + per_call]
                t0 = time.perf_counter()
                up = upsample(features[[row[i] for i in chunk]], h, w)  # (G, C, h, w)
                up = np.ascontiguousarray(up, np.float32)
                t1 = time.perf_counter()
                positions, curvatures = model.strand_decode(up, alone)
                t2 = time.perf_counter()
                timings["upsample"] += t1 - t0
                timings["strand_decoder"] += t2 - t1
                for g, i in enumerate(chunk):
                    outputs[i].positions = positions[g].reshape(3 * POINTS, h * w)
                    outputs[i].curvature_map = curvatures[g].reshape(POINTS, h * w)
                    outputs[i].cells = jobs[i].grid.cells
        if mirrored:
            t0 = time.perf_counter()
            _average_with_mirror(model, jobs, outputs, mirrored, features, row, mirror_features,
                                 alone)  # fmt: skip
            timings["mirror"] += time.perf_counter() - t0
    for out in outputs:
        out.timings = dict(timings)
    return outputs


def _average_with_mirror(
    model: HairNetModel,
    jobs: list[StrandJob],
    outputs: list[StrandOutput],
    mirrored: list[int],
    features: np.ndarray,
    row: dict[int, int],
    mirror_features: np.ndarray,
    alone: bool,
) -> None:
    """Average the `mirrored` jobs' answers (their mirror features in that order) with
    their mirror images', jobs on one grid together (`mirror_average.average`)."""
    groups: dict[tuple[int, int], list[int]] = defaultdict(list)  # grid → rows of mirrored
    for k, i in enumerate(mirrored):
        groups[(jobs[i].grid.height, jobs[i].grid.width)].append(k)
    for shape, ks in groups.items():
        members = [mirrored[k] for k in ks]
        mirror_average.average(
            model,
            mirror_features[ks],
            features[[row[i] for i in members]],
            [(outputs[i].positions, outputs[i].curvature_map) for i in members],
            shape,
            alone,
        )
