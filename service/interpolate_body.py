"""The body of `POST /interpolate`, read: JSON (`InterpolateRequest`), or multipart with
the same fields as form fields (`latents`, `mirror_latents`, `weights`, `corners` as JSON
text) and one `images` file per hairstyle (plus `input=orientation` if they are SPEC §5
PNGs)."""

from __future__ import annotations

import json
from typing import Any

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from pydantic import TypeAdapter, ValidationError

from .admission import Ticket
from .error_answers import ServiceError, invalid
from .flow.offload import in_thread
from .schemas import FORMAT_NAMES, FormatName, InterpolateRequest
from .settings import Settings
from .uploads import check_form

JSON_OFF_LOOP_BYTES = 64 * 1024  # larger JSON is parsed in a worker thread
_FORM_SCALARS = {
    "steps": TypeAdapter(int),
    "strands": TypeAdapter(int),
    "format": TypeAdapter(FormatName),
    "refine": TypeAdapter(bool),
    "bust": TypeAdapter(bool),
    "fit": TypeAdapter(bool),
    "mirror": TypeAdapter(bool),
}

FORM_SCHEMA = {
    "type": "object",
    "properties": {
        "images": {"type": "array", "items": {"type": "string", "format": "binary"}},
        "latents": {"type": "string", "description": "JSON list of latent codes."},
        "mirror_latents": {
            "type": "string",
            "description": "JSON list of the latents' mirror codes (their answers' "
            "`mirror_latent`).",
        },
        "weights": {"type": "string", "description": "JSON list of weights."},
        "corners": {"type": "string", "description": "JSON [s, t]."},
        "steps": {"type": "integer"},
        "strands": {"type": "integer", "default": 1024},
        "format": {"type": "string", "enum": list(FORMAT_NAMES)},
        "refine": {"type": "boolean", "default": True},
        "fit": {
            "type": "boolean",
            "description": "Frames that are one image's own hairstyle (its weight 1) are "
            "fitted to that image in its view (docs/SERVICE.md, Fitting). Default: true; "
            "false for input=orientation with a model without a view head, whose views "
            "would be searched for from the labels alone.",
        },
        "bust": {"type": "boolean", "default": False},
        "mirror": {
            "type": "boolean",
            "description": "Mirror-average the images' answers as /reconstruct's `mirror` "
            "does. Default: the service's `HAIRNET_MIRROR_AVERAGE` (on).",
        },
        "input": {"type": "string", "enum": ["photo", "orientation"], "default": "photo"},
    },
}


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
    fields (latents, mirror_latents, weights, corners) with their JSON types exact."""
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
    for name in ("latents", "mirror_latents", "weights", "corners"):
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
    pool = runtime.stages if runtime is not None else None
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
                req = await in_thread(ticket, _parse_json, body, pool=pool, stage="preprocess")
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
            check_form(form, set(FORM_SCHEMA["properties"]), repeatable=frozenset({"images"}))
            texts = sum(len(v) for _, v in form.multi_items() if isinstance(v, str))
            if texts > JSON_OFF_LOOP_BYTES and ticket is not None:
                req = await in_thread(
                    ticket, _parse_form_fields, form, pool=pool, stage="preprocess"
                )
            else:
                req = _parse_form_fields(form)
            images = form.getlist("images")
            kind = form.get("input", "photo")
            if kind not in ("photo", "orientation"):
                raise invalid("input must be 'photo' or 'orientation'")
            # without a view head an orientation image's view would be the label search's
            # guess: unfitted unless asked
            head = runtime.model.view_head if runtime is not None else None
            if kind == "orientation" and form.get("fit") is None and head is None:
                req = req.model_copy(update={"fit": False})
            return req, images, kind
    except ValidationError as e:
        raise RequestValidationError(e.errors()) from None
    raise ServiceError(
        415,
        "unsupported_media_type",
        "POST /interpolate takes application/json or multipart/form-data"
        + (f", got {ctype}" if ctype else ""),
    )
