"""The fitting stage's settings (`service.reconstruct.fit` states what each does)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FitParams:
    """Lengths in metres; blend_* in guide cells; direct_side: grids up to this side fit
    every strand."""

    tolerance: float = 0.05  # SPEC §4 visibility: what is shortened, extended, faded
    top_layer: float = 0.01  # behind the front-most hair: what follows the field
    fade: float = 0.03
    extend_fraction: float = 0.5
    extend_max: float = 0.10
    min_length: float = 0.01
    screen: float = 0.001  # > 0: traced paths stay near the prediction; 0: integrated
    screen_passes: int = 1  # a second read changed nothing on validation (docs/BENCHMARKS.md)
    shorten: bool = False  # True: a strand leaving the region ends there
    max_extra_steps: int = 200
    max_deviation_deg: float = 0.0  # 0: each traced step takes the field's direction
    smooth_sigma: float = 1.5  # points, as refinement smooths (raw steps are noisy)
    pull_sigma: float = 5.0  # points; < 0: no step 5 (outline)
    pull_margin: float = 1.5  # pixels
    pull_slack: float = 0.5  # pixels
    push_max: float = 16.0  # pixels; 0: the outline is not pushed out
    push_sigma: float = 20.0  # points: a pushed strand bends out as one arc
    pull_bust_margin: float = 0.005
    extend_over_strands: bool = False  # True: extensions run on over covered hair too
    smooth_traced: bool = False
    retrace: bool = False  # True: traced and drawn to the outline twice (flow for time)
    blend_sigma: float = 1.0
    blend_radius: int = 2
    direct_side: int = 48
    guide_side: int = 32  # guide cells per side on denser grids: the network's resolution
