"""`POST /interpolate`: blends of hairstyles through their latent codes (paper appendix A).

The body is JSON (`InterpolateRequest`) with latent codes from earlier answers, or
multipart with the same fields as form fields (`latents`, `weights`, `corners` as JSON
text) and one `images` file per hairstyle (plus `input=orientation` if they are SPEC §5
PNGs). The answer holds one frame per blend: JSON, or for the binary formats the file
itself (one frame) or a ZIP of `frame-NNN.EXT` files (a sequence).
"""

from __future__ import annotations

import json
import time
from itertools import product
from typing import Any

import numpy as np
from fastapi import APIRouter, Request
from fastapi.exceptions import RequestValidationError
from pydantic import TypeAdapter, ValidationError
from starlette.datastructures import UploadFile

from .. import pipeline
from ..admission import Ticket
from ..deps import RuntimeDep, SettingsDep, TicketDep
from ..errors import ServiceError, invalid
from ..forms import check_form
from ..inference.model import POINTS
from ..inference.work import StrandJob
from ..preprocess.errors import PreprocessError
from ..responses import (
    BINARY_CONTENT,
    file_response,
    latent_list,
    server_timing,
    summary,
    timings_ms,
)
from ..schemas import ERROR_RESPONSES, FormatName, InterpolateRequest, InterpolateResponse
from ..settings import Settings

router = APIRouter(tags=["interpolate"])

ANSWER_STRANDS_FACTOR = 4  # one answer holds at most 4 × max_strands strands in all
LATENT_TOLERANCE = 1e-3  # tanh outputs, after float32 rounding and int8 quantisation
JSON_OFF_LOOP_BYTES = 64 * 1024  # larger JSON is parsed in a worker thread
_FORM_SCALARS = {
    "steps": TypeAdapter(int),
    "strands": TypeAdapter(int),
    "format": TypeAdapter(FormatName),
    "refine": TypeAdapter(bool),
    "bust": TypeAdapter(bool),
    "fit": TypeAdapter(bool),
}

_FORM_SCHEMA = {
    "type": "object",
    "properties": {
        "images": {"type": "array", "items": {"type": "string", "format": "binary"}},
        "latents": {"type": "string", "description": "JSON list of latent codes."},
        "weights": {"type": "string", "description": "JSON list of weights."},
        "corners": {"type": "string", "description": "JSON [s, t]."},
        "steps": {"type": "integer"},
        "strands": {"type": "integer", "default": 1024},
        "format": {"type": "string", "enum": ["json", "npz", "glb", "data", "hair", "usd"]},
        "refine": {"type": "boolean", "default": True},
        "fit": {
            "type": "boolean",
            "default": True,
            "description": "Frames that are one image's own hairstyle (its weight 1) are "
            "fitted to that image in its view (docs/SERVICE.md, Fitting).",
        },
        "bust": {"type": "boolean", "default": False},
        "input": {"type": "string", "enum": ["photo", "orientation"], "default": "photo"},
    },
}


def frame_weights(req: InterpolateRequest, k: int, settings: Settings) -> np.ndarray:
    """The blend weights of every frame, (m, k) float64, rows summing to 1."""
    given = [name for name in ("weights", "corners", "steps") if getattr(req, name) is not None]
    if len(given) > 1:
        raise invalid(f"give one of weights, corners and steps, not {' and '.join(given)}")
    if req.weights is not None:
        w = np.asarray(req.weights, np.float64)
        if len(w) != k:
            raise invalid(f"weights has {len(w)} values for {k} hairstyles")
        if not np.isfinite(w).all():  # pragma: no cover - refused by the schema already
            raise invalid("weights must be finite numbers")
        if (w < 0).any():
            raise invalid("weights must not be negative")
        with np.errstate(over="ignore"):
            total = w.sum()
        if not np.isfinite(total):
            raise invalid("the sum of the weights overflows (it must be finite): scale them down")
        if total <= 0:
            raise invalid("weights must not all be zero")
        return (w / total)[None]
    if req.corners is not None:
        if k != 4:
            raise invalid(f"corners needs exactly 4 hairstyles, got {k}")
        s, t = req.corners
        if not (0 <= s <= 1 and 0 <= t <= 1):
            raise invalid("corners [s, t] must both lie in [0, 1]")
        return np.array([[(1 - s) * (1 - t), s * (1 - t), (1 - s) * t, s * t]])
    if req.steps is not None:
        if not 2 <= req.steps <= settings.max_steps:
            raise invalid(f"steps must be between 2 and {settings.max_steps}, got {req.steps}")
        a = np.linspace(0.0, 1.0, req.steps)
        if k == 2:
            return np.stack([1 - a, a], axis=1)
        if k == 4:
            return np.array(
                [[(1 - s) * (1 - t), s * (1 - t), (1 - s) * t, s * t] for t, s in product(a, a)]
            )
        raise invalid(f"steps needs 2 hairstyles (a sequence) or 4 (a grid), got {k}")
    return np.full((1, k), 1.0 / k)


def check_latents(latents: list[list[float]], dim: int) -> np.ndarray:
    """(k, D) float32 codes, checked: length D, values in [-1, 1] (tanh range)."""
    for i, z in enumerate(latents):
        if len(z) != dim:
            raise invalid(f"latents[{i}] has {len(z)} values; this model's codes have {dim}")
    arr = np.asarray(latents, np.float64).reshape(len(latents), dim)
    if not np.isfinite(arr).all():  # pragma: no cover - refused by the schema already
        raise invalid("latents must be finite numbers (no NaN or infinity)")
    bad = np.abs(arr) > 1 + LATENT_TOLERANCE
    if bad.any():
        i, j = map(int, np.argwhere(bad)[0])
        raise invalid(
            f"latents[{i}][{j}] = {arr[i, j]:g} lies outside [-1, 1], the range of the "
            "encoder's codes"
        )
    return np.clip(arr, -1, 1).astype(np.float32)


def _json_field(form, name: str) -> Any:
    value = form.get(name)
    if value is None:
        return None
    if not isinstance(value, str):
        raise invalid(f"{name} must be a text field (JSON), not a file")
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        raise invalid(f"{name} is not valid JSON") from None


def _parse_json(body: bytes) -> InterpolateRequest:
    """The JSON body, types exact (strict: no string or boolean becomes a number)."""
    return InterpolateRequest.model_validate_json(body, strict=True)


def _parse_form_fields(form) -> InterpolateRequest:
    """The form's fields: scalars read from their text (as form fields are), the JSON
    fields (latents, weights, corners) with their JSON types exact."""
    fields: dict[str, Any] = {}
    problems = []
    for name, adapter in _FORM_SCALARS.items():
        value = form.get(name)
        if value is None:
            continue
        if not isinstance(value, str):
            raise invalid(f"{name} must be a text field, not a file")
        try:
            fields[name] = adapter.validate_python(value)
        except ValidationError as e:
            problems += [{**x, "loc": ("body", name, *x["loc"])} for x in e.errors()]
    if problems:
        raise RequestValidationError(problems)
    for name in ("latents", "weights", "corners"):
        value = _json_field(form, name)
        if value is not None:
            fields[name] = value
    # once more as JSON, so the JSON fields get the JSON body's exact types
    return _parse_json(json.dumps(fields).encode())


async def parse(
    request: Request, settings: Settings, runtime=None, ticket: Ticket | None = None
) -> tuple[InterpolateRequest, list, str]:
    """The request as (fields, uploaded image files, input kind). JSON above
    `JSON_OFF_LOOP_BYTES` is parsed in a worker thread (stage `preprocess`)."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    limiter = runtime.cpu if runtime is not None else None
    try:
        if ctype == "application/json":
            body = await request.body()
            if len(body) > settings.max_json_bytes:
                raise ServiceError(
                    413,
                    "too_large",
                    f"the JSON body is larger than the {settings.max_json_bytes}-byte limit",
                )
            if ticket is not None:
                ticket.check("read")
            if len(body) > JSON_OFF_LOOP_BYTES and ticket is not None:
                req = await pipeline.in_thread(
                    ticket, _parse_json, body, limiter=limiter, stage="preprocess"
                )
            else:
                req = _parse_json(body)
            return req, [], "photo"
        if ctype == "multipart/form-data":
            form = await request.form(
                max_files=settings.max_hairstyles,
                max_fields=64,
                max_part_size=settings.max_json_bytes,
            )
            if ticket is not None:
                ticket.check("read")
            check_form(form, set(_FORM_SCHEMA["properties"]), repeatable=frozenset({"images"}))
            texts = sum(len(v) for _, v in form.multi_items() if isinstance(v, str))
            if texts > JSON_OFF_LOOP_BYTES and ticket is not None:
                req = await pipeline.in_thread(
                    ticket, _parse_form_fields, form, limiter=limiter, stage="preprocess"
                )
            else:
                req = _parse_form_fields(form)
            images = form.getlist("images")
            kind = form.get("input", "photo")
            if kind not in ("photo", "orientation"):
                raise invalid("input must be 'photo' or 'orientation'")
            return req, images, kind
    except ValidationError as e:
        raise RequestValidationError(e.errors()) from None
    raise ServiceError(
        415,
        "unsupported_media_type",
        "POST /interpolate takes application/json or multipart/form-data"
        + (f", got {ctype}" if ctype else ""),
    )


@router.post(
    "/interpolate",
    summary="Blend hairstyles through their latent codes",
    response_model=InterpolateResponse,
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                "application/json": {"schema": {"$ref": "#/components/schemas/InterpolateRequest"}},
                "multipart/form-data": {"schema": _FORM_SCHEMA},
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
    req, images, kind = await parse(request, settings, runtime, ticket)
    pipeline.check_strands(req.strands, settings)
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
    if req.latents is not None:
        codes = check_latents(req.latents, runtime.model.info.latent_dim)
    else:
        codes, prepared = await _encode_images(
            runtime, settings, images, kind, ticket, timings, req.fit
        )
    blends = (weights @ codes.astype(np.float64)).astype(np.float32)  # (m, D)
    grid = await pipeline.in_thread(
        ticket, runtime.grids, req.strands, limiter=runtime.cpu, stage="reconstruct"
    )
    t0 = time.perf_counter()
    outs = await pipeline.run_jobs(
        runtime, [StrandJob(latent=z, grid=grid) for z in blends], ticket
    )
    timings["model"] = time.perf_counter() - t0
    answers = [
        await pipeline.in_thread(
            ticket,
            pipeline.deliver,
            runtime,
            out,
            grid,
            req.refine,
            req.format,
            req.bust,
            _fit_target(w, prepared) if req.fit else None,
            limiter=runtime.cpu,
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
            return await pipeline.answer_file(
                runtime, ticket, payloads[0], f.media_type, f.filename, headers
            )
        archive = await pipeline.in_thread(
            ticket, pipeline.zip_frames, payloads, f.extension, limiter=runtime.cpu,
            stage="serialise",
        )  # fmt: skip
        return file_response(archive, "application/zip", "frames.zip", headers)
    content = {
        **summary(runtime.version, grid.count, grid.height, grid.width, ms),
        "frames": [
            {
                "weights": [round(float(x), 6) for x in w],
                "latent": latent_list(o.latent),
                "strands": s,
            }
            for w, o, s in zip(weights, outs, payloads, strict=True)
        ],
    }
    return await pipeline.answer_json(runtime, ticket, content, headers)


def _fit_target(weights: np.ndarray, prepared: list) -> pipeline.FitTarget | None:
    """The image a frame is fitted to: the one whose own hairstyle it is (weight 1); a
    blend of several matches no picture and is left as the network decodes it."""
    if not prepared:
        return None
    i = int(np.argmax(weights))
    if weights[i] < 1.0 - 1e-6 or prepared[i].view is None:
        return None
    return pipeline.FitTarget(prepared[i].image, prepared[i].view)


async def _encode_images(
    runtime,
    settings: Settings,
    images: list,
    kind: str,
    ticket: Ticket,
    timings: dict,
    fit: bool = False,
) -> tuple[np.ndarray, list]:
    """Uploaded images → their latent codes (k, D) float32, one batch through the
    encoder, and their `pipeline.Prepared` (with views when `fit`)."""
    prepared = []
    t0 = time.perf_counter()
    for i, upload in enumerate(images):
        if not isinstance(upload, UploadFile):
            raise invalid(f"images[{i}] must be an uploaded file, not text")
        data = await pipeline.read_upload(upload, f"images[{i}]", settings)
        try:
            prepared.append(
                await pipeline.in_thread(
                    ticket,
                    pipeline.prepare,
                    data,
                    None,
                    kind,
                    settings,
                    False,
                    None,
                    runtime.model.bust if fit else None,
                    limiter=runtime.cpu,
                    stage="preprocess",
                )
            )
        except (ServiceError, PreprocessError) as e:
            status = getattr(e, "status", 422)
            raise ServiceError(status, e.code, f"images[{i}]: {e.message}") from None
    timings["preprocess"] = time.perf_counter() - t0
    outs = await pipeline.run_jobs(runtime, [StrandJob(image=p.image) for p in prepared], ticket)
    return np.stack([o.latent for o in outs]), prepared
