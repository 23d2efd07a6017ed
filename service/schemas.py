"""Request and response schemas of the HTTP API (separate from the internal arrays).

Strand arrays never pass through pydantic on the way out (validating 3 M floats would
cost more than the model): the routers build the JSON themselves and these models only
document the answer in the OpenAPI schema. Requests are validated here.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from hairnet.formats import FORMATS
from hairnet.model_folder import PRECISIONS

# `format`: the JSON answer (written by the API itself), or a file of the format registry
FORMAT_NAMES = ("json", *FORMATS)
FormatName = Literal[FORMAT_NAMES]
InputKind = Literal["photo", "orientation"]
DEFAULT_STRANDS = 1024

Point = list[float]


class ErrorDetail(BaseModel):
    code: str = Field(description="Fixed machine-readable code, e.g. `invalid_parameter`.")
    message: str = Field(description="What went wrong, for a person.")


class ErrorResponse(BaseModel):
    """Every error answer has this shape."""

    error: ErrorDetail


class Health(BaseModel):
    status: Literal["ok"] = "ok"


class Readiness(BaseModel):
    status: Literal["ready", "loading", "draining"]
    model_version: str | None = None


class BatchingInfo(BaseModel):
    workers: int
    max_batch: int
    max_wait_ms: float
    queue_size: int
    request_timeout_s: float


class ModelDescription(BaseModel):
    """`GET /v1/model`."""

    name: str
    version: str
    precision: Literal[PRECISIONS]
    feature_channels: int = Field(description="C of the strand features (N, C, 32, 32).")
    latent_dim: int = Field(description="Length of the latent code z.")
    points_per_strand: int
    max_strands: int
    formats: list[str]
    config: dict = Field(description="Network configuration from model.json.")
    hashes: dict[str, str] = Field(description="sha256 of each loaded model file.")
    batching: BatchingInfo


class Grid(BaseModel):
    height: int = Field(description="Rows H of the upsampled scalp grid (v, back → front).")
    width: int = Field(description="Columns W (u, −x → +x).")


class DebugImages(BaseModel):
    """Base64-encoded PNGs."""

    mask: str | None = Field(None, description="Hair mask at the photo's own resolution.")
    orientation: str = Field(description="The orientation image, false colour.")
    orientation_bgr8: str | None = Field(
        None, description="The 256×256 network input as the official tools store it (BGR)."
    )
    overlay: str | None = Field(None, description="Mask, orientation and bust over the photo.")
    strands: str | None = Field(None, description="Orientation glyphs over the head crop.")
    strands_over_input: str | None = Field(
        None, description="The answer's strands drawn in the view over the input's colours."
    )
    strands_over_photo: str | None = Field(
        None, description="The answer's strands drawn in the view over the photo's crop."
    )


class ViewUsed(BaseModel):
    """The SPEC §4 view the answer was fitted (and drawn) in."""

    rx: float = Field(description="Degrees.")
    ry: float = Field(description="Degrees.")
    rz: float = Field(description="Degrees.")
    tx: float = Field(description="Metres.")
    ty: float = Field(description="Metres.")
    tz: float = Field(description="Metres.")
    source: Literal["pose", "form", "network", "label"] = Field(
        description="`pose`: the photo's head pose; `form`: the `view` field; `network`: "
        "read by the model's view head from the orientation image's code and label; "
        "`label`: searched for from the label channel alone (a model without a view head)."
    )


class ReconstructResponse(BaseModel):
    """`POST /reconstruct` with `format=json`."""

    model_version: str
    strand_count: int
    points_per_strand: int
    point_count: int = Field(description="strand_count × points_per_strand.")
    grid: Grid
    timings: dict[str, float] = Field(description="Milliseconds per stage, and `total`.")
    latent: list[float] = Field(description="The hairstyle's code z, for /interpolate.")
    mirror_latent: list[float] | None = Field(
        None,
        description="The mirror image's code, when the strands were mirror-averaged (in a "
        "binary answer the `X-Mirror-Latent` header): with `latent`, for /interpolate's "
        "`mirror_latents`.",
    )
    strands: list[list[Point]] = Field(
        description="Strands, root first, [x, y, z] in metres, SPEC frame (y up, face +z)."
    )
    fit: bool = Field(description="Whether the strands were fitted to the input.")
    view: ViewUsed | None = Field(
        None, description="The view used (also the `X-View` header); null without fit/debug."
    )
    debug: DebugImages | None = None


class InterpolateRequest(BaseModel):
    """`POST /interpolate` (JSON body; the same fields as form fields with `images`).

    Hairstyles are `latents` (codes from earlier answers) or uploaded `images`. The blend
    is one of: `weights` (one per hairstyle, normalised to sum 1), `corners` = [s, t] for
    the four-corner bilinear blend of four hairstyles ordered (0,0), (1,0), (0,1), (1,1)
    (paper Fig. 12), or `steps` for a sequence (two hairstyles: `steps` blends from the
    first to the second; four: a steps × steps grid, row-major, t then s). None of them:
    equal weights.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    latents: list[list[float]] | None = Field(
        None, description="Latent codes z (each `latent_dim` values in [-1, 1])."
    )
    mirror_latents: list[list[float]] | None = Field(
        None,
        description="With `latents`: each one's `mirror_latent` from its answer. Then every "
        "frame is mirror-averaged as /reconstruct's answers are, so a weight of 1 gives "
        "back that answer; without them frames decode `latents` alone.",
    )
    weights: list[float] | None = Field(None, description="One weight ≥ 0 per hairstyle.")
    corners: tuple[float, float] | None = Field(
        None, description="[s, t] in [0, 1]² for four hairstyles."
    )
    steps: int | None = Field(None, description="Frames of a sequence (2 … max_steps).")
    strands: int = Field(DEFAULT_STRANDS, description="Strands per hairstyle.")
    format: FormatName = "json"
    refine: bool = True
    fit: bool = Field(
        True,
        description="With images: frames that are one image's own hairstyle (its weight "
        "1) are fitted to that image in its view; blends and latents are not fitted.",
    )
    bust: bool = Field(False, description="Add the bust mesh (glb, usd).")
    mirror: bool | None = Field(
        None,
        description="With images: mirror-average their answers as /reconstruct's `mirror` "
        "does. Default: the service's `HAIRNET_MIRROR_AVERAGE` (on). With latents, "
        "`mirror_latents` decide it.",
    )


class Frame(BaseModel):
    weights: list[float] = Field(description="Weight of each input hairstyle in this frame.")
    latent: list[float]
    mirror_latent: list[float] | None = Field(
        None, description="The blend of the mirror codes, for a mirror-averaged frame."
    )
    strands: list[list[Point]]


class InterpolateResponse(BaseModel):
    """`POST /interpolate` with `format=json`."""

    model_version: str
    strand_count: int
    points_per_strand: int
    point_count: int
    grid: Grid
    timings: dict[str, float]
    frames: list[Frame]


ERROR_RESPONSES = {
    400: {"model": ErrorResponse, "description": "Malformed upload."},
    401: {"model": ErrorResponse, "description": "Missing or wrong API key."},
    413: {"model": ErrorResponse, "description": "Body or image too large."},
    415: {"model": ErrorResponse, "description": "Unsupported content or image type."},
    422: {"model": ErrorResponse, "description": "Invalid parameter or unusable image."},
    503: {"model": ErrorResponse, "description": "Overloaded or shutting down; Retry-After."},
    504: {"model": ErrorResponse, "description": "Deadline passed."},
}
