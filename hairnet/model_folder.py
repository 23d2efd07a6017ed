"""The model-folder contract: what a folder of HairNet graphs holds and how its graphs are
called. The exporter (`training/export.py`) writes it, the dev model
(`service/inference/devmodel.py`) imitates it, the loader (`service/inference/model.py`)
checks it; tests and docker/Dockerfile read it from here.

    models/<name>/
      encoder.onnx          image (N, 3, 256, 256) float32 in [0, 1] → z (N, 512) in [-1, 1]
      decoder.onnx          z (N, 512) → features (N, C, 32, 32)
      strand_decoder.onnx   features (N, C, H, W) → positions (N, 3·POINTS, H, W) metres
                            from the root, point-major (channel 3·i + k: axis k of point
                            i), curvatures (N, POINTS, H, W) metres (SPEC §3); N, H, W
                            dynamic
      model.json            name, version, config, feature_channels, and `files`: the hash
                            table, file (relative to the folder) → sha256 hex
      bust.json, scalp.npz  the bust and the GRID × GRID scalp the model was trained against
      int8/                 the same three graphs, smaller
      view_head.npz         optional: the view head (`service.inference.view_head`), the
                            view of an orientation input read from z and its label

This module imports only the camera (numpy) and the standard library.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .camera import IMAGE_SIZE
from .checksum import sha256

POINTS = 100  # points per strand (SPEC §3): the strand decoder's output, the training target
GRID = 32  # the decoder's output grid, the scalp grid of SPEC §2 (scalp.npz)
INPUT_SIZE = IMAGE_SIZE  # the encoder's input side: the SPEC camera's image (SPEC §5)
IMAGE_SHAPE = (3, INPUT_SIZE, INPUT_SIZE)  # one network input


@dataclass(frozen=True)
class Graph:
    """One ONNX graph of the folder: its file and the names of its inputs and outputs."""

    file: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    @property
    def name(self) -> str:
        """The file's stem (`strand_decoder`), also the part's name in the PyTorch model."""
        return self.file.removesuffix(".onnx")

    @property
    def input(self) -> str:
        """The graph's one input."""
        (name,) = self.inputs
        return name


ENCODER = Graph("encoder.onnx", ("image",), ("z",))
DECODER = Graph("decoder.onnx", ("z",), ("features",))
STRAND_DECODER = Graph("strand_decoder.onnx", ("features",), ("positions", "curvatures"))
GRAPHS = (ENCODER, DECODER, STRAND_DECODER)
GRAPH_FILES = tuple(g.file for g in GRAPHS)

META = "model.json"
BUST = "bust.json"
SCALP = "scalp.npz"
GEOMETRY = (BUST, SCALP)
FILES = (*GRAPH_FILES, META, *GEOMETRY)  # what every model folder must hold
VIEW_HEAD = "view_head.npz"
OPTIONAL = (VIEW_HEAD,)  # hashed when present; the service works without them
SMALL = "int8"  # the smaller variant's subfolder, holding GRAPH_FILES again
# precision (HAIRNET_PRECISION) → where its graphs lie, relative to the folder
GRAPH_PREFIXES = {"fp32": "", "int8": f"{SMALL}/"}
PRECISIONS = tuple(GRAPH_PREFIXES)
# model.json's hash table: the geometry and every precision's graphs
HASHED = (
    *GRAPH_FILES,
    *GEOMETRY,
    *(p + f for p in GRAPH_PREFIXES.values() if p for f in GRAPH_FILES),
)


class ModelLoadError(RuntimeError):
    """A model file is missing, corrupt or does not fit the contract; the message names it."""


def output_shapes(n: int, latent_dim: int, channels: int, h: int, w: int) -> dict[str, tuple]:
    """The contracted shape of every graph output, for n inputs and an h × w strand decode."""
    return {
        "z": (n, latent_dim),
        "features": (n, channels, GRID, GRID),
        "positions": (n, 3 * POINTS, h, w),
        "curvatures": (n, POINTS, h, w),
    }


def graph_prefix(precision: str) -> str:
    """Where a precision's graphs lie, relative to the folder: '' (fp32) or 'int8/'."""
    return GRAPH_PREFIXES[precision]


def hash_table(folder: str | Path) -> dict[str, str]:
    """model.json's `files`: each of HASHED, and of OPTIONAL where present → its sha256
    hex digest."""
    present = [f for f in OPTIONAL if (Path(folder) / f).is_file()]
    return {f: sha256(Path(folder) / f) for f in (*HASHED, *present)}


def expected_hashes(meta: dict[str, Any]) -> dict[str, str]:
    """File → sha256 from model.json's `files` (or `hashes`) table; values may be
    "hex", "sha256:hex" or {"sha256": "hex"}."""
    table = meta.get("files", meta.get("hashes", {})) or {}
    out = {}
    if isinstance(table, dict):
        for name, value in table.items():
            if isinstance(value, dict):
                value = value.get("sha256")
            if isinstance(value, str):
                out[name] = value.removeprefix("sha256:").lower()
    return out


def read_json(path: Path) -> dict[str, Any]:
    """A model folder's JSON file (model.json); raises ModelLoadError naming it."""
    if not path.is_file():
        raise ModelLoadError(f"model file {path} is missing")
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ModelLoadError(f"model file {path} is not valid JSON: {e}") from e
    if not isinstance(data, dict):
        raise ModelLoadError(f"model file {path} must hold a JSON object")
    return data


def check_file(path: Path, expected: str | None) -> str:
    """sha256 of a model file; raises ModelLoadError when it is missing or its hash
    differs from `expected` (the hash table's)."""
    if not path.is_file():
        raise ModelLoadError(f"model file {path} is missing")
    digest = sha256(path)
    if expected and digest != expected:
        raise ModelLoadError(
            f"model file {path} is corrupt: sha256 {digest[:12]}… differs from "
            f"model.json's {expected[:12]}…"
        )
    return digest
