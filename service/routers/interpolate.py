"""`POST /interpolate`: blends of hairstyles through their latent codes (paper appendix A).

The body (`service.interpolate_body`) holds latent codes from earlier answers, or one image
per hairstyle; the blend weights come from `service.blending`. The answer holds one frame
per blend: JSON, or for the binary formats the file itself (one frame) or a ZIP of
`frame-NNN.EXT` files (a sequence).
"""

from __future__ import annotations

import time

import numpy as np
from fastapi import APIRouter, Request
from starlette.datastructures import UploadFile

from hairnet.model_folder import POINTS

from .. import interpolate_body
from ..admission import Ticket
from ..answers.fields import latent_list, server_timing, summary, timings_ms
from ..answers.json_body import answer_json
from ..answers.strand_files import BINARY_CONTENT, answer_file, file_response, zip_frames
from ..blending import check_latents, fit_target, frame_weights
from ..deps import RuntimeDep, SettingsDep, TicketDep
from ..error_answers import ServiceError, invalid
from ..flow import deliver, prepare
from ..flow.offload import in_thread, run_jobs
from ..inference.strand_jobs import StrandJob
from ..preprocess.errors import PreprocessError
from ..schemas import ERROR_RESPONSES, InterpolateResponse
from ..settings import Settings
from ..uploads import check_strands, read_upload

router = APIRouter(tags=["interpolate"])

ANSWER_STRANDS_FACTOR = 4  # one answer holds at most 4 × max_strands strands in all


@router.post(
    "/interpolate",
    summary="Blend hairstyles through their latent codes",
    response_model=InterpolateResponse,
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                "application/json": {"schema": {"$ref": "#/components/schemas/InterpolateRequest"}},
                "multipart/form-data": {"schema": interpolate_body.FORM_SCHEMA},
            },
        }
    },
    responses={
        200: {
            "description": "JSON frames, a strand file (one frame) or a ZIP of files.",
            "content": BINARY_CONTENT,
        },
        **ERROR_RESPONSES,
    },
)
async def interpolate(
    request: Request, runtime: RuntimeDep, settings: SettingsDep, ticket: TicketDep
):
    t_start = time.perf_counter()
    req, images, kind = await interpolate_body.parse(request, settings, runtime, ticket)
    check_strands(req.strands, settings)
    if req.latents is not None and images:
        raise invalid("give latents or images, not both")
    k = len(req.latents) if req.latents is not None else len(images)
    if not 2 <= k <= settings.max_hairstyles:
        raise invalid(f"interpolation needs 2 to {settings.max_hairstyles} hairstyles, got {k}")
    weights = frame_weights(req, k, settings)
    total = len(weights) * req.strands
    cap = ANSWER_STRANDS_FACTOR * settings.max_strands
    if total > cap:
        raise invalid(
            f"{len(weights)} frames × {req.strands} strands = {total} strands; one answer "
            f"holds at most {cap}"
        )
    timings: dict[str, float] = {}
    prepared: list = []
    dim = runtime.model.info.latent_dim
    if req.latents is not None:
        if req.mirror is not None:
            raise invalid(
                "mirror goes with images; latents are mirror-averaged when mirror_latents are given"
            )
        codes, mirror_codes = check_latents(req.latents, dim), None
        if req.mirror_latents is not None:
            if len(req.mirror_latents) != k:
                raise invalid(
                    f"mirror_latents needs one code per latent: got {len(req.mirror_latents)} "
                    f"for {k}"
                )
            mirror_codes = check_latents(req.mirror_latents, dim, "mirror_latents")
    else:
        if req.mirror_latents is not None:
            raise invalid("mirror_latents go with latents; images are mirrored by the service")
        codes, mirror_codes, prepared = await _encode_images(
            runtime,
            settings,
            images,
            kind,
            ticket,
            timings,
            req.fit,
            settings.mirror_average if req.mirror is None else req.mirror,
        )
    blends = _blend(weights, codes)  # (m, D)
    mirror_blends = [None] * len(blends) if mirror_codes is None else _blend(weights, mirror_codes)
    grid = await in_thread(
        ticket, runtime.grids, req.strands, pool=runtime.stages, stage="reconstruct"
    )
    t0 = time.perf_counter()
    jobs = [
        StrandJob(latent=z, grid=grid, mirror_average=zm is not None, mirror_latent=zm)
        for z, zm in zip(blends, mirror_blends, strict=True)
    ]
    outs = await run_jobs(runtime, jobs, ticket)
    timings["model"] = time.perf_counter() - t0
    answers = [
        await in_thread(
            ticket,
            deliver.deliver,
            runtime,
            out,
            grid,
            req.refine,
            req.format,
            req.bust,
            fit_target(w, prepared) if req.fit else None,
            pool=runtime.stages,
            stage="reconstruct",
        )
        for out, w in zip(outs, weights, strict=True)
    ]
    if prepared and req.fit:
        timings["fit"] = sum(a.fit_s for a in answers)
    timings["reconstruct"] = sum(a.reconstruct_s for a in answers)
    timings["export"] = sum(a.export_s for a in answers)
    payloads = [a.payload for a in answers]  # files, or strand arrays for json
    timings["total"] = time.perf_counter() - t_start
    runtime.metrics.stages({k: v for k, v in timings.items() if k not in ("total", "model")})
    ms = timings_ms(timings)
    headers = {
        "X-Strand-Count": str(grid.count),
        "X-Points-Per-Strand": str(POINTS),
        "X-Frame-Count": str(len(outs)),
        "Server-Timing": server_timing(ms),
    }
    if req.format != "json":
        f = runtime.formats[req.format]
        if len(payloads) == 1:
            return await answer_file(
                runtime, ticket, payloads[0], f.media_type, f.filename, headers
            )
        archive = await in_thread(
            ticket, zip_frames, payloads, f.extension, pool=runtime.stages, stage="serialise"
        )
        return file_response(archive, "application/zip", "frames.zip", headers)
    content = {
        **summary(runtime.version, grid.count, grid.height, grid.width, ms),
        "frames": [
            {
                "weights": [round(float(x), 6) for x in w],
                "latent": latent_list(o.latent),
                "mirror_latent": None if o.mirror_latent is None else latent_list(o.mirror_latent),
                "strands": s,
            }
            for w, o, s in zip(weights, outs, payloads, strict=True)
        ],
    }
    return await answer_json(runtime, ticket, content, headers)


def _blend(weights: np.ndarray, codes: np.ndarray) -> np.ndarray:
    """(m, k) weights, (k, D) codes → (m, D) float32 blends (summed in float64)."""
    return (weights @ codes.astype(np.float64)).astype(np.float32)


async def _encode_images(
    runtime,
    settings: Settings,
    images: list,
    kind: str,
    ticket: Ticket,
    timings: dict,
    fit: bool = False,
    mirror: bool = False,
) -> tuple[np.ndarray, np.ndarray | None, list]:
    """Uploaded images → their latent codes (k, D) float32, their mirror images' codes
    (k, D) with `mirror`, else None, from one batch through the encoder, and their
    `flow.prepare.Prepared` (with views when `fit`)."""
    prepared = []
    t0 = time.perf_counter()
    for i, upload in enumerate(images):
        if not isinstance(upload, UploadFile):
            raise invalid(f"images[{i}] must be an uploaded file, not text")
        data = await read_upload(upload, f"images[{i}]", settings)
        try:
            prepared.append(
                await in_thread(
                    ticket,
                    prepare.prepare,
                    data,
                    None,
                    kind,
                    settings,
                    False,
                    None,
                    runtime.model.bust if fit and runtime.model.view_head is None else None,
                    pool=runtime.stages,
                    stage="preprocess",
                )
            )
        except (ServiceError, PreprocessError) as e:
            status = getattr(e, "status", 422)
            raise ServiceError(status, e.code, f"images[{i}]: {e.message}") from None
    timings["preprocess"] = time.perf_counter() - t0
    # orientation inputs' views, read from their codes by the view head
    jobs = [
        StrandJob(image=p.image, read_view=fit and p.view is None, mirror_average=mirror)
        for p in prepared
    ]
    outs = await run_jobs(runtime, jobs, ticket)
    for p, o in zip(prepared, outs, strict=True):
        if o.view is not None:
            p.view, p.view_source = o.view, "network"
    mirror_codes = np.stack([o.mirror_latent for o in outs]) if mirror else None
    return np.stack([o.latent for o in outs]), mirror_codes, prepared
