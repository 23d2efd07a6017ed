"""What a request brings, checked: uploaded files, strict multipart forms, the strand
count and the `view` field.

Strict forms: unknown, repeated or empty fields are refused (422), by name. FastAPI's
`Form` parameters ignore fields they do not know, keep the last of repeated ones and read
an empty value as "not given" (the default); a client with a typo (`strand=`) or a form
builder that sends a field twice then gets an answer to a question it did not ask.
`check_form` runs before the route's own parameters are validated.
"""

from __future__ import annotations

from collections import Counter

from fastapi import Request
from starlette.datastructures import UploadFile

from hairnet.camera import View

from .error_answers import ServiceError, invalid
from .settings import Settings

RECONSTRUCT_FIELDS = frozenset(
    "image mask strands format refine debug input bust fit view mirror".split()
)


# ---------------------------------------------------------------------- forms
def _names(names) -> str:
    return ", ".join(repr(n) for n in names)


def check_form(form, known: frozenset[str] | set[str], repeatable: frozenset[str] = frozenset()):
    """raises 422 invalid_parameter naming the unknown, repeated or empty fields."""
    items = list(form.multi_items())
    counts = Counter(name for name, _ in items)
    unknown = sorted(set(counts) - set(known))
    if unknown:
        s = "s" if len(unknown) > 1 else ""
        raise invalid(
            f"unknown form field{s} {_names(unknown)}; the fields are {_names(sorted(known))}"
        )
    repeated = sorted(n for n, c in counts.items() if c > 1 and n not in repeatable)
    if repeated:
        s = "s" if len(repeated) > 1 else ""
        raise invalid(f"form field{s} {_names(repeated)} given more than once")
    empty = sorted({n for n, v in items if isinstance(v, str) and not v.strip()})
    if empty:
        s = "s" if len(empty) > 1 else ""
        raise invalid(
            f"form field{s} {_names(empty)} {'are' if s else 'is'} empty; leave a field out "
            "for its default"
        )


async def strict_reconstruct_form(request: Request) -> None:
    """Dependency of POST /reconstruct (the form FastAPI has read is cached on the request)."""
    check_form(await request.form(), RECONSTRUCT_FIELDS)


# ---------------------------------------------------------------------- fields
async def read_upload(upload: UploadFile | None, name: str, settings: Settings) -> bytes | None:
    """The bytes of an uploaded file field (None when the field is absent)."""
    if upload is None:
        return None
    if not isinstance(upload, UploadFile):  # a plain text field where a file belongs
        raise invalid(f"{name} must be an uploaded file (multipart file field), not text")
    data = await upload.read(settings.max_body_bytes + 1)
    if len(data) > settings.max_body_bytes:
        raise ServiceError(
            413, "too_large", f"{name} is larger than the {settings.max_body_bytes}-byte limit"
        )
    if not data:
        raise ServiceError(400, "empty_image", f"{name} is empty (0 bytes)")
    return data


def parse_view(text: str | None, kind: str) -> View | None:
    """The `view` form field: a JSON object of the six SPEC §4 parameters (missing ones
    0) or six comma-separated numbers rx, ry, rz, tx, ty, tz; None when absent.

    raises : ServiceError 422 naming the bad component (or the malformed field)
    """
    import json

    from .reconstruct.view import NAMES, check_view

    if text is None or not text.strip():
        return None
    if kind != "orientation":
        raise invalid("view is for input=orientation (a photo's view is its head pose)")
    text = text.strip()
    if text.startswith("{"):
        try:
            obj = json.loads(text)
        except ValueError:
            raise invalid("view must be a JSON object or six comma-separated numbers") from None
        if not isinstance(obj, dict):
            raise invalid("view must be a JSON object or six comma-separated numbers")
        unknown = sorted(set(obj) - set(NAMES))
        if unknown:
            raise invalid(f"view has an unknown component {unknown[0]!r} (rx, ry, rz, tx, ty, tz)")
        values = {n: obj.get(n, 0.0) for n in NAMES}
        values = {n: v if not isinstance(v, bool) else None for n, v in values.items()}
    else:
        parts = [p.strip() for p in text.split(",")]
        if len(parts) != 6:
            raise invalid(
                "view must have 6 comma-separated numbers (rx, ry, rz, tx, ty, tz), "
                f"got {len(parts)}"
            )
        values = {}
        for n, p in zip(NAMES, parts, strict=True):
            try:
                values[n] = float(p)
            except ValueError:
                values[n] = p
    try:
        return check_view(values)
    except ValueError as e:
        raise invalid(str(e)) from None


def check_strands(strands: int, settings: Settings) -> int:
    if not 1 <= strands <= settings.max_strands:
        raise invalid(f"strands must be between 1 and {settings.max_strands}, got {strands}")
    return strands
