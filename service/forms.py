"""Strict multipart forms: unknown, repeated or empty fields are refused (422), by name.

FastAPI's `Form` parameters ignore fields they do not know, keep the last of repeated
ones and read an empty value as "not given" (the default); a client with a typo (`strand=`)
or a form builder that sends a field twice then gets an answer to a question it did not
ask. `check_form` runs before the route's own parameters are validated.
"""

from __future__ import annotations

from collections import Counter

from fastapi import Request

from .errors import invalid

RECONSTRUCT_FIELDS = frozenset(
    {"image", "mask", "strands", "format", "refine", "debug", "input", "bust", "fit", "view"}
)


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
