"""Errors of the photo preprocessing, each with a stable code and an HTTP status.

The API maps every `PreprocessError` to a 4xx answer (`status`) with a JSON body
`{"code": ..., "message": ...}`; messages are fixed sentences (numbers filled in), so tests
and clients can rely on them. `ModelUnavailable` is the one server-side error (503): a
configured model file is missing or broken.
"""

from __future__ import annotations


class PreprocessError(Exception):
    """Base class. `code` is a stable machine-readable string, `status` an HTTP status."""

    code: str = "preprocess_error"
    status: int = 422

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def to_dict(self) -> dict[str, str]:
        return {"code": self.code, "message": self.message}


# ------------------------------------------------------------------- intake (the bytes)
class InvalidImage(PreprocessError):
    """The upload cannot be used as an image (parent of the intake errors)."""

    code = "invalid_image"
    status = 400


class EmptyImage(InvalidImage):
    code = "empty_image"


class NotAnImage(InvalidImage):
    code = "not_an_image"
    status = 415


class UnsupportedFormat(InvalidImage):
    code = "unsupported_format"
    status = 415


class TruncatedImage(InvalidImage):
    code = "truncated_image"


class CorruptImage(InvalidImage):
    code = "corrupt_image"


class ImageTooLarge(InvalidImage):
    """More bytes than allowed."""

    code = "image_too_large"
    status = 413


class TooManyPixels(InvalidImage):
    """Width × height (read from the header, before decoding) above the limit."""

    code = "too_many_pixels"
    status = 413


class DecodeTooCostly(InvalidImage):
    """Width × height × channels × bytes per sample (from the header) exceed the decode
    budget (`IntakeLimits.max_decode_bytes`)."""

    code = "decode_too_costly"
    status = 413


class ImageTooSmall(InvalidImage):
    code = "image_too_small"
    status = 422


# ------------------------------------------------------------------- content
class NoFaceFound(PreprocessError):
    code = "no_face"
    status = 422


class InvalidMask(PreprocessError):
    """The uploaded hair mask is unusable (parent of the mask errors)."""

    code = "invalid_mask"
    status = 400


class MaskSizeMismatch(InvalidMask):
    code = "mask_size_mismatch"
    status = 422


class EmptyMask(InvalidMask):
    code = "empty_mask"
    status = 422


class InvalidOrientationImage(PreprocessError):
    """An `input=orientation` upload that is not a 256×256 orientation image."""

    code = "invalid_orientation_image"
    status = 422


class ModelUnavailable(PreprocessError):
    """A model file named by the settings is missing or does not load (server fault)."""

    code = "model_unavailable"
    status = 503
