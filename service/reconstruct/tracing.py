"""Step 3 of the fitting: the guides' visible parts re-traced along the input's field."""

from __future__ import annotations

import math

import cv2
import numpy as np

from hairnet import orientation
from hairnet.bust import Bust
from hairnet.camera import FOCAL_PX, IMAGE_SIZE, View, camera_matrix

from . import trace_kernels as tk
from .fit_params import FitParams
from .visibility import seen_in


def hair_field(image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(3, 256, 256) SPEC §5 input → cos φ, sin φ (256, 256) float32 (straight from the
    channels, no angle needed), hair (256, 256) bool."""
    image = np.asarray(image, np.float32)
    cos_phi = np.ascontiguousarray(2.0 * image[0] - 1.0)
    return cos_phi, np.ascontiguousarray(image[1]), image[2] == orientation.LABEL_HAIR


def trace(
    guides: np.ndarray, image: np.ndarray, view: View, bust: Bust, params: FitParams
) -> tuple[np.ndarray, np.ndarray]:
    """Steps 2–3 on the guide strands.

    guides : (m, p, 3) float32 metres, absolute
    returns : fitted (m, p, 3) float32 (rows of untraced guides 0); traced (m,) bool
    """
    guides = np.ascontiguousarray(guides, np.float32)
    m, p = guides.shape[:2]
    dev = math.radians(params.max_deviation_deg)
    cos_phi, sin_phi, hair = hair_field(image)
    cam = camera_matrix(view)
    v = seen_in(guides, cam, bust, params.tolerance, params.top_layer)
    fitted = np.zeros_like(guides)
    traced = np.empty(m, np.bool_)
    if params.extend_over_strands:
        covered = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.bool_)
    else:  # what the predicted strands cover, gaps between neighbours closed
        drawn = np.isfinite(v.zbuf).astype(np.uint8)
        covered = cv2.morphologyEx(drawn, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)) > 0
    tk.trace_strands(
        guides, v.px, v.depth, v.visible, v.top, cos_phi, sin_phi, hair, cam,
        FOCAL_PX, IMAGE_SIZE / 2, params.fade, params.extend_fraction, params.extend_max,
        params.min_length, params.max_extra_steps, math.cos(dev), math.sin(dev), covered,
        params.shorten, params.screen, params.screen_passes, fitted, traced,
    )  # fmt: skip
    return fitted, traced
