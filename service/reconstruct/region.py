"""The input's hair as the fitting reads it: the region, its direction field, and the
nearest pixel in and out of it. It depends on the SPEC §5 input alone, so the service
computes it beside the network (`Region.of` on another stage thread) and the fitting,
which must wait for the network's strands, does not."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hairnet import orientation


def nearest_pixel(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every pixel the nearest pixel of `mask`: its centre col, row and the distance
    to it, (S, S) float32 each (0 on the mask; float32 holds the centres and OpenCV's
    distances exactly, at half the memory the fitting reads); all NaN / inf when the
    mask is empty."""
    if not mask.any():
        nan = np.full(mask.shape, np.nan, np.float32)
        return nan, nan.copy(), np.full(mask.shape, np.inf, np.float32)
    dist, labels = cv2.distanceTransformWithLabels(
        (~mask).astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
    )
    # labels number the zero (mask) pixels in raster order
    row, col = np.divmod(np.flatnonzero(mask).astype(np.int32)[labels - 1], mask.shape[1])
    half = np.float32(0.5)
    return col.astype(np.float32) + half, row.astype(np.float32) + half, dist


@dataclass(frozen=True)
class Region:
    """hair : (S, S) bool the hair label; cos_phi, sin_phi : (S, S) float32 the field's
    direction (2·ch0 − 1 and ch1, no angle needed); to_hair, to_edge : `nearest_pixel` of
    the hair and of the rest (col, row, distance), where step 5 pulls and pushes points."""

    hair: np.ndarray
    cos_phi: np.ndarray
    sin_phi: np.ndarray
    to_hair: tuple[np.ndarray, np.ndarray, np.ndarray]
    to_edge: tuple[np.ndarray, np.ndarray, np.ndarray]

    @classmethod
    def of(cls, image: np.ndarray) -> Region:
        """(3, S, S) SPEC §5 input → its region."""
        image = np.asarray(image, np.float32)
        hair = image[2] == orientation.LABEL_HAIR
        return cls(
            hair,
            np.ascontiguousarray(2.0 * image[0] - 1.0),
            np.ascontiguousarray(image[1]),
            nearest_pixel(hair),
            nearest_pixel(~hair),
        )

    @property
    def empty(self) -> bool:
        return not self.hair.any()
