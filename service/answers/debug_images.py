"""The debug images of an answer (`debug=true`): the stages' PNGs and the strands drawn in
the input's view, base64 in the JSON answer."""

from __future__ import annotations

import base64
from typing import TYPE_CHECKING

import numpy as np

from hairnet import orientation

from ..reconstruct import reprojection

if TYPE_CHECKING:
    from ..flow.prepare import Prepared


def orientation_pngs(image: np.ndarray) -> dict[str, bytes]:
    """The debug PNGs of an `input=orientation` upload: its hair label as the mask, its
    directions in false colour and as the official tools' BGR image."""
    from ..preprocess import debug as pp_debug

    hair = (image[2] == orientation.LABEL_HAIR).astype(np.uint8) * 255
    return {
        "mask": pp_debug.png(hair),
        "orientation": pp_debug.png(pp_debug.orientation_colour(image)),
        "orientation_bgr8": pp_debug.png(orientation.to_bgr8(image)),
    }


def strand_pngs(hair: np.ndarray, prepared: Prepared) -> dict[str, bytes]:
    """The answer's strands drawn in the input's view: over the orientation image's
    colours (`strands_over_input`) and, for photos, over the photo's SPEC crop
    (`strands_over_photo`); 512×512 PNGs."""
    import cv2

    from ..preprocess import debug as pp_debug

    big = 512
    colours = cv2.resize(
        pp_debug.orientation_colour(prepared.image), (big, big), interpolation=cv2.INTER_NEAREST
    )
    over_input = reprojection.draw_over(colours // 2, hair, prepared.view)
    out = {"strands_over_input": pp_debug.png(over_input)}
    if prepared.crop is not None:
        photo = cv2.resize(prepared.crop, (big, big), interpolation=cv2.INTER_LINEAR)
        out["strands_over_photo"] = pp_debug.png(reprojection.draw_over(photo, hair, prepared.view))
    return out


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
