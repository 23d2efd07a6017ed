"""Probes and model description: `GET /healthz`, `GET /readyz`, `GET /v1/model`."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from hairnet.model_folder import POINTS

from ..deps import RuntimeDep, SettingsDep
from ..schemas import ERROR_RESPONSES, BatchingInfo, Health, ModelDescription, Readiness

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="Liveness: the process answers")
async def healthz() -> Health:
    return Health()


@router.get(
    "/readyz",
    response_model=Readiness,
    summary="Readiness: the model is loaded and warmed up",
    responses={503: {"model": Readiness, "description": "Loading or draining."}},
)
async def readyz(request: Request):
    runtime = getattr(request.app.state, "runtime", None)
    if runtime is not None and runtime.ready and not runtime.draining:
        return Readiness(status="ready", model_version=runtime.version)
    status = "draining" if runtime is not None and runtime.draining else "loading"
    body = Readiness(status=status, model_version=runtime.version if runtime else None)
    return JSONResponse(body.model_dump(), status_code=503)


@router.get(
    "/v1/model",
    response_model=ModelDescription,
    summary="The loaded model: version, configuration, file hashes",
    responses={k: ERROR_RESPONSES[k] for k in (401, 503)},
)
async def model_info(runtime: RuntimeDep, settings: SettingsDep) -> ModelDescription:
    info = runtime.model.info
    return ModelDescription(
        name=info.name,
        version=info.version,
        precision=info.precision,
        feature_channels=info.feature_channels,
        latent_dim=info.latent_dim,
        points_per_strand=POINTS,
        max_strands=settings.max_strands,
        formats=["json", *runtime.formats],
        config=info.config,
        hashes=info.hashes,
        batching=BatchingInfo(
            workers=settings.workers,
            max_batch=settings.max_batch,
            max_wait_ms=settings.max_wait_ms,
            queue_size=settings.queue_size,
            request_timeout_s=settings.request_timeout_s,
        ),
    )
