"""The request pipeline shared by the routers: upload → network input → model → strands → file.

`prepare` is the one place that calls the photo preprocessing (`service.preprocess`:
`preprocess` for photos, `orientation_upload` for `input=orientation`). Everything
CPU-heavy runs in worker threads (`in_thread`, at most one per core) or in the model's
batching workers, never on the event loop, answers are serialised there too (`answer`).
Each stage starts with a check of the request's deadline (`admission.Ticket`, counted from
arrival): a request past it is cut there (504) instead of answering late.
"""

from __future__ import annotations

import base64
import io
import threading
import time
import zipfile
from dataclasses import dataclass, field

import anyio
import numpy as np
from fastapi import Response
from starlette.datastructures import UploadFile

from hairnet import orientation
from hairnet.camera import IMAGE_SIZE, View

from .admission import Ticket
from .errors import ServiceError, invalid
from .inference.batching import DeadlineExceeded, QueueFull
from .inference.model import POINTS
from .inference.work import StrandJob, StrandOutput
from .reconstruct import fit as fitting
from .reconstruct.density import StrandGrid
from .reconstruct.refine import absolute, reconstruct
from .runtime import Runtime
from .settings import Settings, cpu_cores


@dataclass
class Prepared:
    """image : (3, 256, 256) float32 in [0, 1] (SPEC §5); timings : stage → seconds;
    debug : name → PNG bytes (mask, orientation, overlay) when asked for;
    view : the SPEC view the input was seen from (the photo's head pose, the `view` form
        field, or estimated from the label channel); view_source : 'pose' | 'form' |
        'label'; crop : (256, 256, 3) uint8 BGR photo in the SPEC frame (debug only)."""

    image: np.ndarray
    timings: dict[str, float] = field(default_factory=dict)
    debug: dict[str, bytes] | None = None
    view: View | None = None
    view_source: str = "pose"
    crop: np.ndarray | None = None


# ---------------------------------------------------------------------- uploads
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


def view_header(view: View) -> str:
    """The `X-View` header: rx,ry,rz,tx,ty,tz (degrees, metres)."""
    return ",".join(f"{float(x):.4g}" for x in view.as_array())


def view_json(view: View | None, source: str) -> dict | None:
    """The answer's `view` object (None when no view was needed)."""
    if view is None:
        return None
    return {
        **{k: round(float(getattr(view, k)), 4) for k in ("rx", "ry", "rz", "tx", "ty", "tz")},
        "source": source,
    }


def check_strands(strands: int, settings: Settings) -> int:
    if not 1 <= strands <= settings.max_strands:
        raise invalid(f"strands must be between 1 and {settings.max_strands}, got {strands}")
    return strands


# ---------------------------------------------------------------------- network input
_PREPROCESS_SETTINGS: dict[tuple, object] = {}


def _intake_limits(settings: Settings, min_side: int = 32):
    from .preprocess import IntakeLimits

    return IntakeLimits(
        settings.max_body_bytes, settings.max_image_pixels, min_side, settings.max_decode_bytes
    )


def _preprocess_settings(settings: Settings):
    """The preprocessing's settings derived from ours (built once per combination)."""
    from .preprocess import PreprocessSettings

    # a photo's preprocessing is one request's serial chain of small graphs: all cores
    key = (settings.max_body_bytes, settings.max_image_pixels, settings.max_decode_bytes)
    if key not in _PREPROCESS_SETTINGS:
        _PREPROCESS_SETTINGS[key] = PreprocessSettings(
            limits=_intake_limits(settings), threads=cpu_cores()
        )
    return _PREPROCESS_SETTINGS[key]


def prepare(
    data: bytes,
    mask: bytes | None,
    kind: str,
    settings: Settings,
    debug: bool,
    view: View | None = None,
    bust=None,
) -> Prepared:
    """Upload bytes → network input (runs in a worker thread).

    The one call site of the photo preprocessing: `service.preprocess.preprocess` for a
    photo, `service.preprocess.orientation_upload` for `input=orientation` (a SPEC §5 PNG
    as the official HairNet tools store it). Their `PreprocessError`s become 4xx answers.

    view : for `input=orientation`, the view it was seen from (the `view` form field);
        None: estimated from its label channel against `bust` (when a bust is given)
    """
    from . import preprocess as pp

    t0 = time.perf_counter()
    if kind == "orientation":
        if mask is not None:
            raise invalid("mask cannot be combined with input=orientation (the label is the mask)")
        image = pp.orientation_upload(data, _intake_limits(settings, min_side=1))
        pngs = None
        if debug:
            from .preprocess import debug as pp_debug

            hair = (image[2] == orientation.LABEL_HAIR).astype(np.uint8) * 255
            pngs = {
                "mask": pp_debug.png(hair),
                "orientation": pp_debug.png(pp_debug.orientation_colour(image)),
                "orientation_bgr8": pp_debug.png(orientation.to_bgr8(image)),
            }
        timings = {"preprocess": time.perf_counter() - t0}
        source = "form"
        if view is None and bust is not None:
            from .reconstruct.view import estimate_view

            t1 = time.perf_counter()
            view, source = estimate_view(image, bust), "label"
            timings["view"] = time.perf_counter() - t1
        return Prepared(image, timings, pngs, view, source)
    s = _preprocess_settings(settings)
    result = pp.preprocess(data, mask, s, debug_images=debug)
    timings = {"preprocess": time.perf_counter() - t0}
    timings |= {f"preprocess.{k}": v / 1000.0 for k, v in result.timings_ms.items() if k != "total"}
    image = np.ascontiguousarray(result.image, np.float32)
    crop = _photo_crop(data, result.pose.crop, s) if debug else None
    pngs = dict(result.debug_png) if debug else None
    return Prepared(image, timings, pngs, result.view, "pose", crop)


def _photo_crop(data: bytes, crop: np.ndarray, s) -> np.ndarray:
    """The photo in the 256-px SPEC frame, BGR: the preprocessing's own crop transform
    (`HeadPose.crop`, full-resolution photo px → SPEC px) on the decoded photo."""
    import cv2

    from .preprocess import face, intake

    decoded = intake.decode_image(data, s.limits, s.max_work_pixels)
    to_spec = crop @ np.diag([1.0 / decoded.scale, 1.0 / decoded.scale, 1.0])
    rgb = face.warp(decoded.rgb, to_spec, (IMAGE_SIZE, IMAGE_SIZE), border_value=(0, 0, 0))
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)


def prepare_job(
    runtime: Runtime,
    data: bytes,
    mask: bytes | None,
    kind: str,
    settings: Settings,
    debug: bool,
    strands: int,
    view: View | None = None,
    fit: bool = False,
) -> tuple[Prepared, StrandGrid]:
    """`prepare` and the strand grid of `strands` in one worker-thread hop (runs in one).

    fit : the view is needed (estimated for `input=orientation` when `view` is None)
    """
    bust = runtime.model.bust if fit else None
    return prepare(data, mask, kind, settings, debug, view, bust), runtime.grids(strands)


def debug_json(pngs: dict[str, bytes] | None) -> dict | None:
    """PNG bytes → base64 strings for the JSON answer."""
    if pngs is None:
        return None
    out = {k: base64.b64encode(v).decode("ascii") for k, v in pngs.items()}
    for name in (
        "mask", "overlay", "orientation_bgr8", "strands", "strands_over_input",
        "strands_over_photo",
    ):  # fmt: skip
        out.setdefault(name, None)
    return out


# ---------------------------------------------------------------------- model + strands
async def in_thread(
    work: Ticket | float,
    fn,
    *args,
    limiter: anyio.CapacityLimiter | None = None,
    stage: str | None = None,
):
    """fn(*args) in a worker thread, given up at the deadline.

    work : the request's `Ticket` (its deadline, counted from arrival), or a deadline
        (time.monotonic seconds)
    limiter : at most this many such calls at once (`Runtime.cpu`: one per core, so that
        per-request numpy work cannot starve the model worker of the cores)
    stage : the stage's name in `hairnet_admission_total` (with a ticket)
    raises DeadlineExceeded when the deadline has passed before the stage starts (also
    after waiting for a core) or passes while it runs (the thread runs on, its result is
    dropped; it holds the ticket until it ends, so the admission budget is given back only
    when its CPU is free)
    """
    ticket = work if isinstance(work, Ticket) else None
    deadline = ticket.deadline if ticket is not None else float(work)
    if ticket is not None and stage is not None:
        ticket.check(stage)
    elif time.monotonic() >= deadline:
        raise DeadlineExceeded()
    state = {"started": False, "abandoned": False}
    lock = threading.Lock()

    def run():
        with lock:
            if state["abandoned"]:
                return None
            state["started"] = True
        try:
            if time.monotonic() >= deadline:  # waited past it for a core
                raise DeadlineExceeded()
            return fn(*args)
        finally:
            if ticket is not None:
                ticket.drop()

    if ticket is not None:
        ticket.hold()
    try:
        with anyio.fail_after(max(deadline - time.monotonic(), 0.0)):
            return await anyio.to_thread.run_sync(run, abandon_on_cancel=True, limiter=limiter)
    except (TimeoutError, DeadlineExceeded):
        if ticket is not None and stage is not None:
            ticket.expired(stage)
        raise DeadlineExceeded() from None
    finally:
        with lock:
            never_ran = not state["started"]
            state["abandoned"] = True
        if never_ran and ticket is not None:
            ticket.drop()


async def run_jobs(
    runtime: Runtime, jobs: list[StrandJob], work: Ticket | float
) -> list[StrandOutput]:
    """Send jobs through the batching queue, at most one batch at a time; results in order.

    (Submitting in batch-sized chunks keeps a long sequence from filling the queue alone.)
    work : the request's Ticket (stage `model`), or a deadline
    """
    ticket = work if isinstance(work, Ticket) else None
    deadline = ticket.deadline if ticket is not None else float(work)
    outs: list[StrandOutput] = []
    size = runtime.settings.max_batch
    for start in range(0, len(jobs), size):
        if ticket is not None:
            ticket.check("model")
        try:
            outs += await runtime.batcher.submit_many(jobs[start : start + size], deadline)
        except DeadlineExceeded:
            if ticket is not None:
                ticket.expired("model")
            raise
        except QueueFull:
            if ticket is not None:
                ticket.admission.count("model", "refused")
            raise
    return outs


class BodyPieces(Response):
    """A 200 answer whose body is sent as several pieces (no join into one buffer)."""

    def __init__(self, pieces: list[bytes], media_type: str, headers: dict[str, str]):
        self.pieces = pieces
        super().__init__(b"", media_type=media_type, headers=headers)
        length = str(sum(len(p) for p in pieces)).encode()
        self.raw_headers = [
            (k, length if k == b"content-length" else v) for k, v in self.raw_headers
        ]

    async def __call__(self, scope, receive, send) -> None:
        await send(
            {"type": "http.response.start", "status": self.status_code, "headers": self.raw_headers}
        )
        last = len(self.pieces) - 1
        for i, piece in enumerate(self.pieces):
            await send({"type": "http.response.body", "body": piece, "more_body": i < last})
        if not self.pieces:
            await send({"type": "http.response.body", "body": b""})


async def answer_json(runtime: Runtime, ticket: Ticket, content: object, headers: dict) -> Response:
    """The JSON answer, serialised off the event loop in pieces (stage `serialise`)."""
    from .responses import dumps_json_pieces

    pieces = await in_thread(
        ticket, dumps_json_pieces, content, limiter=runtime.cpu, stage="serialise"
    )
    return BodyPieces(pieces, "application/json", headers)


async def answer_file(
    runtime: Runtime, ticket: Ticket, data: bytes, media_type: str, filename: str, headers: dict
) -> Response:
    from .responses import file_response

    ticket.check("serialise")
    return file_response(data, media_type, filename, headers)


@dataclass(frozen=True)
class FitTarget:
    """What the fitting stage fits to: image (3, 256, 256) SPEC §5 input and its view."""

    image: np.ndarray
    view: View


def fit_change(
    runtime: Runtime, out: StrandOutput, grid: StrandGrid, target: FitTarget
) -> fitting.Change:
    """The fitting stage (`service.reconstruct.fit`) on the network's absolute strands."""
    params = runtime.fit_params
    plan = fitting.guide_cache(grid.height, grid.width, grid.cells, params)
    guides = absolute(out.positions, grid.roots, out.cells, plan.strands)
    return fitting.change(plan, guides, target.image, target.view, runtime.model.bust, params)


def finish(
    runtime: Runtime,
    out: StrandOutput,
    grid: StrandGrid,
    refine: bool,
    change: fitting.Change | None = None,
) -> np.ndarray:
    """Network output → final strands (n, 100, 3) float32 metres (paper §3.4), moved by
    the fitting stage's change first when one is given."""
    shift = None if change is None else (change.index, change.rows)
    return reconstruct(
        out.positions,
        out.curvature_map,
        grid.roots,
        runtime.model.bust,
        runtime.params,
        refine=refine,
        phase_seed=grid.cells,
        threads=int(runtime.cpu.total_tokens) if runtime.cpu else 1,
        cells=out.cells,
        shift=shift,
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


def strand_pngs(hair: np.ndarray, prepared: Prepared) -> dict[str, bytes]:
    """The answer's strands drawn in the input's view: over the orientation image's
    colours (`strands_over_input`) and, for photos, over the photo's SPEC crop
    (`strands_over_photo`); 512×512 PNGs."""
    import cv2

    from .preprocess import debug as pp_debug

    big = 512
    colours = cv2.resize(
        pp_debug.orientation_colour(prepared.image), (big, big), interpolation=cv2.INTER_NEAREST
    )
    out = {"strands_over_input": pp_debug.png(fitting.draw_over(colours // 2, hair, prepared.view))}
    if prepared.crop is not None:
        photo = cv2.resize(prepared.crop, (big, big), interpolation=cv2.INTER_LINEAR)
        out["strands_over_photo"] = pp_debug.png(fitting.draw_over(photo, hair, prepared.view))
    return out


# ---------------------------------------------------------------------- files
def export(
    runtime: Runtime,
    fmt: str,
    strands: np.ndarray,
    latent: np.ndarray,
    grid: StrandGrid,
    bust: bool,
) -> bytes:
    """Strands → file bytes in a binary format (every format but json). GLB and USD
    carry the groom attributes (`hairnet.formats.groom`): root (u, v) and guide flag of
    each strand from its grid cell, widths tapering to the tip."""
    f = runtime.formats[fmt]
    mesh = runtime.bust_mesh() if bust else None
    if fmt == "npz":
        return f.dumps(strands, roots=grid.roots, latent=latent.astype(np.float32))
    if fmt in ("glb", "usd"):
        from hairnet.formats.groom import Groom

        groom = Groom.of(grid.root_uv(), grid.guides())
        return f.dumps(strands, bust_mesh=mesh, groom=groom)
    return f.dumps(strands)


def zip_frames(files: list[bytes], extension: str) -> bytes:
    """Several files of one format → one ZIP archive (frame-000.ext, …), stored."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for i, data in enumerate(files):
            z.writestr(f"frame-{i:03d}.{extension}", data)
    return buf.getvalue()


def strands_json(strands: np.ndarray):
    """(n, p, 3) float32 → what `responses.dumps_json` writes as nested lists, 0.1 mm.

    With orjson: the rounded float32 array itself (orjson writes numpy arrays natively,
    about 5× faster than building lists: 0.3 s instead of 1.5 s for 30K strands on 2 busy
    cores); without: `hairnet.formats.arrays.to_json` lists.
    """
    from hairnet.formats.arrays import JSON_DECIMALS, to_json

    try:
        import orjson  # noqa: F401
    except ImportError:
        return to_json(strands)
    return np.round(np.asarray(strands, np.float32), JSON_DECIMALS) + np.float32(0.0)


__all__ = [
    "POINTS",
    "Prepared",
    "Delivered",
    "FitTarget",
    "check_strands",
    "parse_view",
    "view_header",
    "view_json",
    "debug_json",
    "deliver",
    "export",
    "finish",
    "fit_change",
    "in_thread",
    "answer_json",
    "answer_file",
    "BodyPieces",
    "prepare",
    "prepare_job",
    "read_upload",
    "run_jobs",
    "strands_json",
    "zip_frames",
]
