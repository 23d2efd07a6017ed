"""ONNX sessions of the preprocessing models, created on first use and cached.

The default models are the MediaPipe conversions shipped in `models/third_party/mediapipe/`
(see its NOTICE and `tools/convert_mediapipe/convert.py`); nothing is downloaded. The face
parsing model is optional and named by the settings (`face_parsing.FaceParsingModel`).

Sessions come from `hairnet.onnx_session` (docs/SPEC.md §10: a fixed intra-op thread count,
no inter-op parallelism, no spinning).
"""

from __future__ import annotations

import threading
from pathlib import Path

from . import errors

REPO_ROOT = Path(__file__).resolve().parents[2]
MEDIAPIPE_DIR = REPO_ROOT / "models" / "third_party" / "mediapipe"

FACE_DETECTOR = "face_detection_short_range.onnx"  # (1, 128, 128, 3) RGB in [-1, 1]
FACE_LANDMARKS = "face_landmark.onnx"  # (1, 192, 192, 3) RGB in [0, 1]
SELFIE = "selfie_segmentation.onnx"  # (1, 256, 256, 3) RGB in [0, 1]


class SessionCache:
    """onnxruntime sessions by file path, shared by all requests (sessions are thread-safe).

    threads : intra-op threads per session
    """

    def __init__(self, threads: int = 2) -> None:
        self.threads = threads
        self._sessions: dict[Path, object] = {}
        self._lock = threading.Lock()

    def get(self, path: str | Path):
        """The `onnxruntime.InferenceSession` for `path`; raises ModelUnavailable."""
        path = Path(path)
        with self._lock:
            sess = self._sessions.get(path)
            if sess is None:
                sess = self._sessions[path] = self._load(path)
        return sess

    def clear(self) -> None:
        """Drop every session (their memory goes with the last reference)."""
        with self._lock:
            self._sessions.clear()

    def _load(self, path: Path):
        from hairnet.onnx_session import onnx_session

        if not path.is_file():
            raise errors.ModelUnavailable(f"model file {path.name} is missing")
        try:
            return onnx_session(path, self.threads)
        except Exception as exc:  # onnxruntime raises its own exception types
            raise errors.ModelUnavailable(f"model file {path.name} does not load") from exc


_DEFAULT: SessionCache | None = None


def default_cache(threads: int = 2) -> SessionCache:
    """The process-wide cache (created on first call) for library use (`preprocess`
    without `cache`: training's photo-made inputs, scripts); the service passes its
    runtime's own."""
    global _DEFAULT
    if _DEFAULT is None or _DEFAULT.threads != threads:
        _DEFAULT = SessionCache(threads)
    return _DEFAULT
