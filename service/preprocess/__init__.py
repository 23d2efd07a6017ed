"""Portrait preprocessing: photo → SPEC §5 orientation image, head view and hair mask.

Entry points: `preprocess` (photo bytes, optional mask bytes) and `orientation_upload`
(an orientation image stored as the official HairNet tools store it). Errors are
`PreprocessError` subclasses carrying `code` and an HTTP `status` (see `errors`).
"""

from .default_mask import DefaultMaskSettings
from .errors import PreprocessError
from .face_parsing import FaceParsingModel
from .intake import IntakeLimits
from .orientation_field import FilterBank
from .orientation_png import orientation_upload
from .photo_input import PreprocessResult, preprocess
from .preprocess_settings import PreprocessSettings

__all__ = [
    "DefaultMaskSettings",
    "FaceParsingModel",
    "FilterBank",
    "IntakeLimits",
    "PreprocessError",
    "PreprocessResult",
    "PreprocessSettings",
    "orientation_upload",
    "preprocess",
]
