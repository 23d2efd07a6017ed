"""The three HairNet graphs as onnxruntime sessions, plus the data shipped beside them.

A model folder (its contract: `hairnet.model_folder`) holds `encoder.onnx`, `decoder.onnx`,
`strand_decoder.onnx`, `model.json`, `bust.json`, `scalp.npz`, an `int8/` variant of the
three graphs, and optionally the view head (`view_head`). `HairNetModel.load` checks every
file it needs (present, matching the hash in `model.json` where one is given, loadable,
with the contracted input and output names) and raises `ModelLoadError` naming the file, so
that a broken deployment fails at start-up instead of on the first request.

Sessions come from `hairnet.onnx_session` (docs/SPEC.md §10: no spinning, which halves the
time of the chained sessions on 2 cores).

By default each graph run gets one thread and the service runs one model worker per core:
on a busy server that does more work per core than onnxruntime's own threads, which wait
on each other inside every small run (on 2 cores at 16 clients, 2 workers × 1 thread
served more requests a second than 1 × 2). Large strand-decoder calls are where threads
pay off (at 30K strands two threads beat one, and beat two half-height slices run side by
side; docs/BENCHMARKS.md, "Figures moved out of the code"), and so does a batch that runs
alone, with the other cores idle. Both go to a second set of sessions with `wide_threads`
each: `HairNetModel.alone` tells a batch whether another one is running, and `runs_wide`
is the one place that picks the set.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hairnet import model_folder as contract
from hairnet.bust import Bust
from hairnet.model_folder import ModelLoadError
from hairnet.onnx_session import onnx_session
from hairnet.scalp import Scalp

from .view_head import ViewHead, feature_width

WIDE_CELLS = 8192  # strand-decoder calls over more feature cells (N·H·W) use `wide`


def runs_wide(alone: bool, cells: int = 0) -> bool:
    """The one choice between the two session sets: True → the `wide` sessions (a thread
    per core), False → the narrow ones (`intra_op_threads`).

    alone : the run's batch is the only one running (`HairNetModel.alone`): the other
        cores are idle, so this run may take them
    cells : feature cells (N·H·W) of a strand decode (0 for the encoder and decoder); over
        WIDE_CELLS threads pay off even beside another batch (docs/BENCHMARKS.md)
    A model without wide sessions runs everything on the narrow ones (`_session`).
    """
    return alone or cells > WIDE_CELLS


@dataclass(frozen=True)
class ModelInfo:
    """What `GET /v1/model` reports.

    hashes : file name (relative to the model folder) → sha256 hex digest, as loaded
    """

    name: str
    version: str
    precision: str
    feature_channels: int
    latent_dim: int
    config: dict[str, Any]
    hashes: dict[str, str]
    directory: str


@dataclass
class HairNetModel:
    """Loaded graphs and shipped geometry; its methods are thread-safe (onnxruntime's Run is).

    bust : the body of the collision loss and the final push-out
    scalp : the 32×32 root table shipped with the model
    sessions : graph name → onnxruntime session with `intra_op_threads`
    wide : the same graphs with `wide_threads` (None when not more), for batches that run
        alone and for strand decodes over WIDE_CELLS cells
    view_head : reads an orientation input's view from its code (None: the folder has none)
    """

    info: ModelInfo
    bust: Bust
    scalp: Scalp
    sessions: dict[str, Any] = field(repr=False)
    wide: dict[str, Any] | None = field(default=None, repr=False)
    view_head: ViewHead | None = field(default=None, repr=False)
    _running: int = field(default=0, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(
        cls,
        model_dir: str | Path,
        precision: str = "fp32",
        intra_op_threads: int = 1,
        inter_op_threads: int = 1,
        wide_threads: int = 1,
    ) -> HairNetModel:
        """Load and check a model folder; raises ModelLoadError naming the faulty file.

        wide_threads : threads of the `wide` sessions (none are made when it is not more
            than intra_op_threads)
        """
        root = Path(model_dir)
        if not root.is_dir():
            raise ModelLoadError(f"model folder {root} does not exist")
        meta_path = root / contract.META
        meta = contract.read_json(meta_path)
        expected = contract.expected_hashes(meta)
        prefix = contract.graph_prefix(precision)
        graph_dir = root / prefix

        hashes: dict[str, str] = {}
        for name in contract.GEOMETRY:
            hashes[name] = contract.check_file(root / name, expected.get(name))
        try:
            bust = Bust.load(root / contract.BUST)
        except (ValueError, KeyError, TypeError) as e:
            raise ModelLoadError(f"model file {root / contract.BUST} is not a bust: {e}") from e
        try:
            scalp = Scalp.load(root / contract.SCALP)
        except Exception as e:  # zipfile/pickle/key errors all mean the same here
            raise ModelLoadError(f"model file {root / contract.SCALP} is not a scalp: {e}") from e

        def session(path: Path, threads: int):
            try:
                return onnx_session(path, threads, inter_op_threads)
            except Exception as e:
                raise ModelLoadError(f"model file {path} could not be loaded: {e}") from e

        sessions = {}
        for graph in contract.GRAPHS:
            path = graph_dir / graph.file
            hashes[prefix + graph.file] = contract.check_file(
                path, expected.get(prefix + graph.file)
            )
            sess = session(path, intra_op_threads)
            got_in = tuple(i.name for i in sess.get_inputs())
            got_out = tuple(o.name for o in sess.get_outputs())
            if got_in != graph.inputs or got_out != graph.outputs:
                raise ModelLoadError(
                    f"model file {path} has inputs {got_in} and outputs {got_out}; "
                    f"expected {graph.inputs} → {graph.outputs}"
                )
            sessions[graph.name] = sess

        latent_dim = _static_dim(sessions[contract.ENCODER.name].get_outputs()[0].shape, 1, 512)
        channels = _static_dim(sessions[contract.DECODER.name].get_outputs()[0].shape, 1, None)
        cfg = meta.get("config", {}) if isinstance(meta.get("config"), dict) else {}
        channels = int(meta.get("feature_channels", cfg.get("feature_channels", channels or 0)))
        if channels <= 0:
            raise ModelLoadError(f"model file {meta_path} gives no feature_channels")
        info = ModelInfo(
            name=str(meta.get("name", root.name)),
            version=str(meta.get("version", "0")),
            precision=precision,
            feature_channels=channels,
            latent_dim=latent_dim,
            config=cfg,
            hashes=hashes,
            directory=str(root),
        )
        wide = None
        if wide_threads > intra_op_threads:
            wide = {g.name: session(graph_dir / g.file, wide_threads) for g in contract.GRAPHS}
        head = None
        head_path = root / contract.VIEW_HEAD
        if head_path.is_file():
            hashes[contract.VIEW_HEAD] = contract.check_file(
                head_path, expected.get(contract.VIEW_HEAD)
            )
            head = ViewHead.load(head_path)
        model = cls(info=info, bust=bust, scalp=scalp, sessions=sessions, wide=wide,
                    view_head=head)  # fmt: skip
        model._check_shapes(meta_path)
        return model

    def _check_shapes(self, meta_path: Path) -> None:
        """One tiny run through the three graphs: shapes must match the contract."""
        try:
            z = self.encode(np.zeros((1, *contract.IMAGE_SHAPE), np.float32))
            f = self.decode(z)
            p, c = self.strand_decode(f[:, :, :2, :3])
        except Exception as e:
            raise ModelLoadError(f"model in {self.info.directory} fails a test run: {e}") from e
        want = contract.output_shapes(1, self.info.latent_dim, self.info.feature_channels, 2, 3)
        for key, arr in zip(want, (z, f, p, c), strict=True):
            if arr.shape != want[key]:
                raise ModelLoadError(
                    f"model in {self.info.directory}: {key} has shape {arr.shape}, "
                    f"expected {want[key]} (see {meta_path.name})"
                )
        if self.view_head is not None:
            width = feature_width(self.info.latent_dim)
            if self.view_head.weights[0].shape[0] != width:
                raise ModelLoadError(
                    f"model file {Path(self.info.directory) / contract.VIEW_HEAD} reads "
                    f"{self.view_head.weights[0].shape[0]} inputs; this encoder gives {width}"
                )

    def warm_up(self) -> None:
        """One small run through every session (a session's first run is slow), and one
        strand decode over WIDE_CELLS cells (it sizes the wide session's memory arena)."""
        side = math.isqrt(WIDE_CELLS) + 1
        for alone in (False, True) if self.wide else (False,):
            f = self.decode(
                self.encode(np.zeros((1, *contract.IMAGE_SHAPE), np.float32), alone), alone
            )
            self.strand_decode(f, alone)
        self.strand_decode(np.zeros((1, self.info.feature_channels, side, side), np.float32))

    @contextmanager
    def alone(self) -> Iterator[bool]:
        """`with model.alone() as alone:` around one batch; alone is True when no other
        batch is running and there are `wide` sessions, so that this one may take every
        core (`runs_wide` makes the choice, graph run by graph run)."""
        with self._lock:
            self._running += 1
            first = self._running == 1
        try:
            yield first and self.wide is not None
        finally:
            with self._lock:
                self._running -= 1

    # ------------------------------------------------------------------ graphs
    def _session(self, graph: str, alone: bool, cells: int = 0):
        """The session of `graph` for a run (alone, over `cells` feature cells)."""
        if self.wide is not None and runs_wide(alone, cells):
            return self.wide[graph]
        return self.sessions[graph]

    def encode(self, images: np.ndarray, alone: bool = False) -> np.ndarray:
        """images : (N, 3, 256, 256) float32 in [0, 1] → z : (N, 512) float32 in [-1, 1]."""
        return self._session(contract.ENCODER.name, alone).run(
            None, {contract.ENCODER.input: images}
        )[0]

    def decode(self, z: np.ndarray, alone: bool = False) -> np.ndarray:
        """z : (N, 512) float32 → features : (N, C, 32, 32) float32."""
        return self._session(contract.DECODER.name, alone).run(None, {contract.DECODER.input: z})[0]

    def strand_decode(
        self, features: np.ndarray, alone: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """features : (N, C, H, W) float32 → positions (N, 300, H, W) root-relative metres,
        curvatures (N, 100, H, W) metres (on the sessions `runs_wide` picks)."""
        n, _, h, w = features.shape
        session = self._session(contract.STRAND_DECODER.name, alone, n * h * w)
        p, c = session.run(None, {contract.STRAND_DECODER.input: features})
        return p, c


def _static_dim(shape: list, axis: int, default: int | None) -> int | None:
    dim = shape[axis] if len(shape) > axis else None
    return dim if isinstance(dim, int) and dim > 0 else default
