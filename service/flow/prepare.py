"""Upload bytes → network input: the one call site of the photo preprocessing.

`prepare` calls `service.preprocess.preprocess` for a photo and
`service.preprocess.orientation_upload` for `input=orientation`; it runs in a worker thread.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hairnet.camera import IMAGE_SIZE, View

from ..answers.debug_images import orientation_pngs
from ..cores import cpu_cores
from ..error_answers import invalid
from ..reconstruct.density import StrandGrid
from ..reconstruct.region import Region
from ..runtime import Runtime
from ..settings import Settings


@dataclass
class Prepared:
    """image : (3, 256, 256) float32 in [0, 1] (SPEC §5); timings : stage → seconds;
    debug : name → PNG bytes (mask, orientation, overlay) when asked for;
    view : the SPEC view the input was seen from (the photo's head pose, the `view` form
        field, read by the model's view head, or estimated from the label channel);
        view_source : 'pose' | 'form' | 'network' | 'label';
    crop : (256, 256, 3) uint8 BGR photo in the SPEC frame (debug only);
    region : the input's hair as the fitting reads it, when computed ahead (`fit_ahead`)."""

    image: np.ndarray
    timings: dict[str, float] = field(default_factory=dict)
    debug: dict[str, bytes] | None = None
    view: View | None = None
    view_source: str = "pose"
    crop: np.ndarray | None = None
    region: Region | None = None


_PREPROCESS_SETTINGS: dict[tuple, object] = {}


def _intake_limits(settings: Settings, min_side: int = 32):
    from ..preprocess import IntakeLimits

    return IntakeLimits(
        settings.max_body_bytes, settings.max_image_pixels, min_side, settings.max_decode_bytes
    )


def _preprocess_settings(settings: Settings):
    """The preprocessing's settings derived from ours (built once per combination)."""
    from ..preprocess import PreprocessSettings
    from ..preprocess.face_parsing import FaceParsingModel

    parsing = None
    if settings.face_parsing_model is not None:  # mask source b (docs/SERVICE.md)
        parsing = FaceParsingModel(
            settings.face_parsing_model,
            input_size=settings.face_parsing_input_size,
            hair_labels=tuple(settings.face_parsing_hair_labels),
        )
    # a photo's preprocessing is one request's serial chain of small graphs: all cores
    key = (settings.max_body_bytes, settings.max_image_pixels, settings.max_decode_bytes, parsing)
    if key not in _PREPROCESS_SETTINGS:
        _PREPROCESS_SETTINGS[key] = PreprocessSettings(
            limits=_intake_limits(settings), threads=cpu_cores(), face_parsing=parsing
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
    sessions=None,
) -> Prepared:
    """Upload bytes → network input (runs in a worker thread).

    The one call site of the photo preprocessing: `service.preprocess.preprocess` for a
    photo, `service.preprocess.orientation_upload` for `input=orientation` (a SPEC §5 PNG
    as the official HairNet tools store it). Their `PreprocessError`s become 4xx answers.

    view : for `input=orientation`, the view it was seen from (the `view` form field);
        None: estimated from its label channel against `bust` (when a bust is given)
    sessions : the preprocessing's onnxruntime sessions (`Runtime.preprocess_sessions`;
        None: a cache of this process's own)
    """
    from .. import preprocess as pp

    t0 = time.perf_counter()
    if kind == "orientation":
        if mask is not None:
            raise invalid("mask cannot be combined with input=orientation (the label is the mask)")
        image = pp.orientation_upload(data, _intake_limits(settings, min_side=1))
        pngs = orientation_pngs(image) if debug else None
        prepared = Prepared(image, {"preprocess": time.perf_counter() - t0}, pngs, view, "form")
        if view is None and bust is not None:
            estimate_label_view(prepared, bust)
        return prepared
    s = _preprocess_settings(settings)
    result = pp.preprocess(data, mask, s, debug_images=debug, cache=sessions)
    timings = {"preprocess": time.perf_counter() - t0}
    timings |= {f"preprocess.{k}": v / 1000.0 for k, v in result.timings_ms.items() if k != "total"}
    image = np.ascontiguousarray(result.image, np.float32)
    crop = _photo_crop(data, result.pose.crop, s) if debug else None
    pngs = dict(result.debug_png) if debug else None
    return Prepared(image, timings, pngs, result.view, "pose", crop)


def estimate_label_view(prepared: Prepared, bust) -> Prepared:
    """Fill in the view of an orientation input from its label channel against `bust`
    (`reconstruct.view.estimate_view`), timed as "view". It reads the input alone, so the
    router runs it beside the network (runs in a worker thread)."""
    from ..reconstruct.view import estimate_view

    t0 = time.perf_counter()
    prepared.view, prepared.view_source = estimate_view(prepared.image, bust), "label"
    prepared.timings["view"] = time.perf_counter() - t0
    return prepared


def fit_ahead(prepared: Prepared, bust, estimate: bool, region: bool) -> Prepared:
    """What the fitting needs of the input alone, so that the router runs it beside the
    network and the fitting, which waits for the network's strands, does not: the view
    when `estimate` (`estimate_label_view`) and, with `region`, the hair region
    (`reconstruct.region`), timed as "fit.region" (runs in a worker thread)."""
    if estimate:
        estimate_label_view(prepared, bust)
    if not region:
        return prepared
    t0 = time.perf_counter()
    prepared.region = Region.of(prepared.image)
    prepared.timings["fit.region"] = time.perf_counter() - t0
    return prepared


def _photo_crop(data: bytes, crop: np.ndarray, s) -> np.ndarray:
    """The photo in the 256-px SPEC frame, BGR: the preprocessing's own crop transform
    (`HeadPose.crop`, full-resolution photo px → SPEC px) on the decoded photo."""
    import cv2

    from ..preprocess import affine, intake

    decoded = intake.decode_image(data, s.limits, s.max_work_pixels)
    to_spec = crop @ np.diag([1.0 / decoded.scale, 1.0 / decoded.scale, 1.0])
    rgb = affine.warp(decoded.rgb, to_spec, (IMAGE_SIZE, IMAGE_SIZE), border_value=(0, 0, 0))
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
    prepared = prepare(data, mask, kind, settings, debug, view, bust, runtime.preprocess_sessions)
    return prepared, runtime.grids(strands)
