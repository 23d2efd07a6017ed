"""What the app holds while it runs: the model, its batching queue, its thread pools
(service/pools.py, closed by `Runtime.stop`), the preprocessing's onnxruntime sessions,
caches, flags.

Created in the app's lifespan (`Runtime.start`), reached by the routers through the
`RuntimeDep` dependency alias (service/deps.py), so tests can swap it.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass, field, fields, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from hairnet.model_folder import IMAGE_SHAPE

from .admission import Admission
from .inference.batching import Batcher
from .inference.model import HairNetModel
from .inference.strand_jobs import StrandJob, run_batch
from .metrics import Metrics
from .pools import Pools
from .reconstruct import fit, refine
from .reconstruct import view as view_estimate
from .reconstruct.density import GridCache
from .reconstruct.refine import RefineParams
from .schemas import DEFAULT_STRANDS
from .settings import Settings

log = logging.getLogger("hairnet.service")
# a 256-px copy of tests/data/grace_hopper.jpg (U.S. Navy photograph, public domain)
WARMUP_PHOTO = Path(__file__).parent / "preprocess" / "warmup_portrait.jpg"


def refine_params(settings: Settings) -> RefineParams:
    """§3.4 refinement's parameters: the settings of the same names."""
    return RefineParams(**{f.name: getattr(settings, f.name) for f in fields(RefineParams)})


@dataclass
class Runtime:
    """The running service's state.

    ready : loaded and warmed up, not draining
    draining : SIGTERM received: new requests are refused, accepted ones finish
    """

    settings: Settings
    model: HairNetModel
    batcher: Batcher
    grids: GridCache
    metrics: Metrics
    params: RefineParams
    formats: dict[str, Any]
    pools: Pools | None = None  # every thread pool (service/pools.py)
    admission: Admission | None = None  # the one admission point (service/admission.py)
    preprocess_sessions: Any = None  # preprocess.model_sessions.SessionCache, a thread per core
    fit_params: fit.FitParams = field(default_factory=fit.FitParams)
    ready: bool = False
    draining: bool = False
    _mesh: Any = field(default=None, repr=False)

    @property
    def version(self) -> str:
        return self.model.info.version

    def fit_params_for(self, photo: bool) -> fit.FitParams:
        """The fitting's parameters for a photo or an orientation input: `fit_params` with
        `retrace` as the `fit_retrace` setting says for that kind of input."""
        mode = self.settings.fit_retrace
        retrace = mode == "always" or (mode == "photo" and photo)
        return replace(self.fit_params, retrace=retrace)

    @classmethod
    async def start(cls, settings: Settings, metrics: Metrics) -> Runtime:
        """Load the model (raises ModelLoadError naming the file), start the batcher, warm up."""
        from threadpoolctl import threadpool_limits

        from hairnet.formats import FORMATS

        from .cores import cpu_cores
        from .preprocess import intake
        from .preprocess.model_sessions import SessionCache

        intake.set_max_decodes(settings.max_decodes)

        # OpenBLAS's idle threads spin after each matrix product and take the cores from
        # onnxruntime: one BLAS thread makes every batch faster, small ones most
        # (docs/BENCHMARKS.md, "Figures moved out of the code")
        threadpool_limits(settings.blas_threads, user_api="blas")
        pools = Pools.start(settings)
        try:
            model = await pools.run(
                HairNetModel.load,
                settings.model_dir,
                settings.precision,
                settings.intra_op_threads,
                settings.inter_op_threads,
                wide_threads=pools.refine_threads,  # a thread per core
            )
        except BaseException:
            await pools.close(timeout=0)
            raise
        batcher = Batcher(
            partial(run_batch, model),
            max_batch=settings.max_batch,
            max_wait=settings.max_wait_ms / 1000.0,
            queue_size=settings.queue_size,
            workers=settings.workers,
            observer=metrics,
            executor=pools.model,
        )
        await batcher.start()
        rt = cls(
            settings=settings,
            model=model,
            batcher=batcher,
            grids=GridCache(model.bust, model.scalp),
            metrics=metrics,
            params=refine_params(settings),
            formats=dict(FORMATS),
            pools=pools,
            admission=Admission(
                settings.admission_capacity,
                settings.request_timeout_s,
                settings.retry_after_s,
                metrics,
            ),
            # a photo's preprocessing is one request's serial chain of small graphs: all cores
            preprocess_sessions=SessionCache(cpu_cores()),
        )
        info = model.info
        metrics.info.labels(info.name, info.version, info.precision).set(1)
        if settings.warmup:
            await rt.warm_up()
        rt.ready = True
        log.info("model %s %s (%s) ready", info.name, info.version, info.precision)
        return rt

    async def warm_up(self) -> None:
        """One batch through the batcher at the default density, one run through every
        session, the reconstruction and fitting kernels (first runs are slow), the view
        estimate's silhouette bank, the preprocessing's sessions, and one photo through the
        preprocessing (a process's first decode, detection and mask took ~0.3 s more)."""
        t0 = time.perf_counter()
        grid = self.grids(DEFAULT_STRANDS)
        image = np.zeros(IMAGE_SHAPE, np.float32)
        image[2, 64:192, 64:192] = 1.0
        deadline = time.monotonic() + max(self.settings.request_timeout_s, 60.0)
        job = StrandJob(image=image, grid=grid, mirror_average=self.settings.mirror_average)
        jobs = [job] * min(2, self.settings.max_batch)
        await self.batcher.submit_many(jobs, deadline)
        run = self.pools.run if self.pools is not None else asyncio.to_thread
        await run(self.model.warm_up)  # every session of both thread sets
        await run(refine.warm_up)  # numba: compile, or load its cache
        await run(fit.warm_up)
        await run(view_estimate.warm_up, self.model.bust)  # silhouette bank
        await run(self._load_preprocess_sessions)
        await run(self._warm_photo)
        log.info("warm-up took %.0f ms", 1000 * (time.perf_counter() - t0))

    async def stop(self) -> None:
        """Drain: refuse new jobs, finish the accepted ones, stop the workers, close the
        pools (waiting for the threads of requests that were given up)."""
        self.ready = False
        self.draining = True
        await self.batcher.close(timeout=self.settings.drain_timeout_s)
        if self.pools is not None:
            await self.pools.close(timeout=self.settings.drain_timeout_s)
        if self.preprocess_sessions is not None:
            self.preprocess_sessions.clear()

    def _warm_photo(self) -> None:
        """One portrait (`WARMUP_PHOTO`) prepared as a request's upload is: the first JPEG
        decode, face detection and hair mask of a process are slow (lazy imports, the
        sessions' first runs), and without this the first user pays for them. A failure
        is logged; the photos that need what failed are answered as they would be."""
        from .flow import prepare

        try:
            prepare.prepare(
                WARMUP_PHOTO.read_bytes(), None, "photo", self.settings, False,
                sessions=self.preprocess_sessions,
            )  # fmt: skip
        except Exception as exc:  # a warm-up never stops the start
            log.warning("preprocessing warm-up: %s", exc)

    def _load_preprocess_sessions(self) -> None:
        """The built-in preprocessing models' sessions, so the first photo does not pay for
        them; a missing file is logged here and answered 503 when a photo needs it."""
        from .preprocess import errors as pp_errors
        from .preprocess import model_sessions as ms

        for name in (ms.FACE_DETECTOR, ms.FACE_LANDMARKS, ms.SELFIE):
            try:
                self.preprocess_sessions.get(ms.MEDIAPIPE_DIR / name)
            except pp_errors.ModelUnavailable as exc:
                log.warning("preprocessing: %s", exc)

    @property
    def stages(self):
        """The executor of the requests' CPU stages (None: the loop's default)."""
        return self.pools.stages if self.pools is not None else None

    def bust_mesh(self):
        """The bust as a triangle mesh (trimesh), built once."""
        if self._mesh is None:
            self._mesh = self.model.bust.mesh()
        return self._mesh
