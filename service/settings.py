"""Service settings: one validated pydantic-settings class, read from `HAIRNET_*` variables.

Every field below is documented in the README's settings table (generated from the
`Field` descriptions: `python -m service.settings_table` prints it). Unsafe or nonsensical
values are refused at start-up with a message naming the variable, instead of producing a
server that misbehaves under load.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import NoDecode, SettingsConfigDict

from hairnet.model_folder import PRECISIONS

from . import cores
from .access_settings import AccessSettings

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_MODEL_DIR = ROOT / "models" / "hairnet-v1"
MAX_DEFAULT_WORKERS = 16  # each batch in flight holds its own buffers, large at 30K strands


class Settings(AccessSettings):
    """HairNet service configuration. Environment variable = `HAIRNET_` + field name."""

    model_config = SettingsConfigDict(env_prefix="HAIRNET_", extra="forbid", frozen=True)

    # ---------------------------------------------------------------- server
    host: str = Field("127.0.0.1", description="Address `python -m service` binds to.")
    port: int = Field(8000, ge=1, le=65535, description="Port `python -m service` binds to.")
    static_dir: Path = Field(
        ROOT / "web" / "dist", description="Web page served at `/` when the folder exists."
    )
    drain_timeout_s: float = Field(
        30.0, gt=0, le=600, description="On SIGTERM: seconds accepted requests get to finish."
    )

    # ---------------------------------------------------------------- model
    model_dir: Path = Field(DEFAULT_MODEL_DIR, description="Model folder (docs/ARCHITECTURE.md).")
    precision: Literal[PRECISIONS] = Field(
        "fp32", description="Graphs to load: `fp32` (model_dir) or `int8` (model_dir/int8)."
    )
    intra_op_threads: int = Field(
        1,
        ge=1,
        le=256,
        description="onnxruntime threads in one run of the HairNet graphs (batches that run "
        "alone and strand decodes over 8,192 cells use one per core, as photo preprocessing "
        "does).",
    )
    inter_op_threads: int = Field(1, ge=1, le=64, description="onnxruntime inter-op threads.")
    blas_threads: int = Field(
        1,
        ge=1,
        le=256,
        description="numpy's BLAS threads (feature upsampling); more spin and slow the model.",
    )
    warmup: bool = Field(True, description="Run one batch before turning ready.")
    stage_nice: int = Field(
        5,
        ge=0,
        le=19,
        description="Nice steps the pool threads (stages, model workers, refinement) and the "
        "threads onnxruntime and OpenCV start from them run below the event loop, which "
        "admits, refuses and answers /healthz (0: the same).",
    )

    # ---------------------------------------------------------------- batching
    workers: int = Field(
        default_factory=lambda: min(cores.cpu_cores(), MAX_DEFAULT_WORKERS),
        ge=1,
        le=64,
        description="Model worker threads, batches in flight (default: the CPU cores, at most "
        "16; one thread each beats one worker with several threads on a busy server).",
    )
    max_batch: int = Field(8, ge=1, le=256, description="Most requests in one model call.")
    max_wait_ms: float = Field(
        5.0,
        ge=0,
        le=1000,
        description="Longest a batch waits for more requests, ms (only while every other "
        "model worker is busy).",
    )
    queue_size: int = Field(
        64, ge=1, le=100_000, description="Requests waiting for the model; beyond: 503."
    )
    max_in_flight: int = Field(
        0,
        ge=0,
        le=100_000,
        description="Admission budget: requests using the CPU at once (preprocessing, model, "
        "reconstruction, export), admitted at arrival before their body is read; beyond, or "
        "when the measured rate says the deadline cannot be met: an immediate 503 "
        "(0: workers + queue_size).",
    )
    retry_after_s: int = Field(
        1,
        ge=1,
        le=3600,
        description="Retry-After of a 503 while no service rate has been measured yet (else it "
        "is computed from the rate), and while draining, seconds.",
    )
    request_timeout_s: float = Field(
        30.0,
        gt=0,
        le=3600,
        description="Per-request deadline, counted from arrival; a request past it is cut at "
        "the next stage: 504, never a late answer.",
    )

    # ---------------------------------------------------------------- requests
    max_body_bytes: int = Field(
        20 * 1024 * 1024, ge=1024, le=1 << 30, description="Largest request body, bytes; 413."
    )
    max_image_pixels: int = Field(
        40_000_000, ge=65_536, le=1 << 30, description="Largest decoded upload, pixels; 413."
    )
    max_decode_bytes: int = Field(
        160_000_000,
        ge=1 << 20,
        le=1 << 34,
        description="Decode budget of one image, bytes: width × height × channels × bytes "
        "per sample from its header, checked before decoding; 413 `decode_too_costly` "
        "(default: an 8-bit RGBA at the pixel limit; what its decode costs in memory: "
        "docs/BENCHMARKS.md, `python -m bench.decode_memory`).",
    )
    max_decodes: int = Field(
        2, ge=1, le=64, description="Images decoded at once; more wait (bounds peak memory)."
    )
    max_json_bytes: int = Field(
        1 << 20,
        ge=4096,
        le=1 << 30,
        description="Largest JSON body of /interpolate, and JSON text field of its form, "
        "bytes; 413 (16 codes of 512 values take about 150 kB). Above 64 kB parsed off the "
        "event loop.",
    )
    max_strands: int = Field(
        30_000, ge=1, le=100_000, description="Most strands one hairstyle may ask for."
    )
    max_hairstyles: int = Field(16, ge=2, le=256, description="Most inputs of one /interpolate.")
    max_steps: int = Field(16, ge=2, le=64, description="Largest `steps` of /interpolate.")

    # ---------------------------------------------------------------- reconstruction
    smooth_sigma: float = Field(
        1.5, ge=0, le=20, description="Gaussian smoothing along strands, in points (§3.4)."
    )
    curl_threshold: float = Field(
        0.0005, ge=0, le=0.1, description="Curvature excess (m) that triggers added detail."
    )
    curl_period: float = Field(
        0.02, gt=0.001, le=0.5, description="Period of added curls along a strand, metres."
    )
    curl_max_radius: float = Field(
        0.03, ge=0, le=0.1, description="Largest radius of added curls, metres."
    )
    push_out_margin: float = Field(
        0.001, ge=0, le=0.05, description="Distance kept from the bust's surface, metres."
    )
    fit_retrace: Literal["photo", "always", "never"] = Field(
        "photo",
        description="Which inputs the fitting traces twice (`FitParams.retrace`): photos, "
        "where the network's guess lies far from the picture and one pass leaves much of "
        "the flow unfollowed (docs/BENCHMARKS.md), every input, or none. A second pass "
        "costs most of the fitting stage again.",
    )

    mirror_average: bool = Field(
        True,
        description="Average an image's strands with those of its mirror image, mirrored back "
        "(`service.inference.mirror_average`): a second encoder, decoder and 32×32 "
        "strand-decoder pass for a lower error (docs/BENCHMARKS.md). The default of "
        "/reconstruct's and /interpolate's `mirror` field (with images; latents are averaged "
        "when their `mirror_latents` come with them).",
    )

    # ---------------------------------------------------------------- edge (uvicorn)
    max_header_bytes: int = Field(
        65_536,
        ge=1024,
        le=1 << 24,
        description="Largest request head (request line and headers), bytes; beyond: 431 and "
        "the connection closed.",
    )
    max_headers: int = Field(
        100, ge=8, le=10_000, description="Most header fields in a request; beyond: 431."
    )
    header_timeout_s: float = Field(
        10.0,
        gt=0,
        le=600,
        description="Seconds a connection gets to send a complete request head (from its "
        "opening, or the end of its last answer); then 408 and closed.",
    )
    keep_alive_s: int = Field(
        5, ge=1, le=600, description="Idle keep-alive connections are closed after this, s."
    )
    max_connections: int = Field(
        1000,
        ge=16,
        le=1_000_000,
        description="Connections and requests uvicorn serves at once (limit_concurrency); "
        "beyond: its own 503.",
    )

    # ---------------------------------------------------------------- photo preprocessing
    face_parsing_model: Path | None = Field(
        None,
        description="An ONNX face-parsing model (BiSeNet-like: docs/SERVICE.md, Photo "
        "preprocessing) as the hair mask source; empty (default): the built-in mask.",
    )
    face_parsing_input_size: int = Field(
        512, ge=32, le=2048, description="The face-parsing model's input side, pixels."
    )
    face_parsing_hair_labels: Annotated[list[int], NoDecode] = Field(
        [17],
        description="Its hair class indices, comma-separated (CelebAMask-HQ order: 17).",
    )

    @field_validator("face_parsing_hair_labels", mode="before")
    @classmethod
    def _labels(cls, value: object) -> object:
        if isinstance(value, str):
            return [int(v) for v in value.split(",") if v.strip()]
        return value

    @model_validator(mode="after")
    def _consistent(self) -> Settings:
        if self.queue_size < self.max_batch:
            raise ValueError("queue_size must be at least max_batch")
        return self

    @property
    def admission_capacity(self) -> int:
        """Requests admitted at once (`max_in_flight`, or workers + queue_size)."""
        return self.max_in_flight or self.workers + self.queue_size


@lru_cache
def get_settings() -> Settings:
    """The process-wide settings (cached: the environment is read once)."""
    return Settings()
