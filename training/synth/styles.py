"""Hairstyle classes (SPEC §8, the paper's Table 1) and the random parameters of a style.

A style is a handful of numbers; `training.synth.grow` turns it into strands. Ranges are
chosen so every class of Table 1 is reachable and its strands look like that class.

Generator v2 adds what v1 lacked against real hairstyle collections: long hair that
drapes in front of one or both shoulders (decided with the parting), hair over one
shoulder, hair tucked behind the ears, short cuts that lie close to the scalp with
tapered sides and nape, side-swept fringes, and the class mix of a real collection.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

LENGTHS = ("XS", "S", "M", "L", "XL", "XXL")
# longest strand, metres (SPEC §8); XXL is capped at 0.9 m so tips stay near the image
LENGTH_RANGES = {
    "XS": (0.02, 0.05),
    "S": (0.05, 0.15),
    "M": (0.15, 0.30),
    "L": (0.30, 0.50),
    "XL": (0.50, 0.70),
    "XXL": (0.70, 0.90),
}
CLASSES = tuple(f"{n} {c}" for n in LENGTHS for c in ("straight", "curly"))
# How often each class is drawn: the paper authors' classing of the 343 USC-HairSalon
# hairstyles (XS 20, S 110/19, M 28/65, L 29/27, XL 27/23, XXL 5/0, straight/curly). The two
# classes that collection lacks (XS curly, XXL curly) keep a small weight so that every
# class stays reachable.
CLASS_WEIGHTS = np.array([20, 3, 110, 19, 28, 65, 29, 27, 27, 23, 5, 2], np.float64)

# where long hair falls (Style.drape)
DRAPE_BEHIND, DRAPE_FRONT, DRAPE_SPLIT, DRAPE_SHOULDER = range(4)
DRAPES = ("behind", "front", "split", "over one shoulder")


@dataclass(frozen=True)
class Drapes:
    """How often long hair falls each way (`DRAPES` order) for a centre parting, a side
    parting and hair combed back; and the range of root z (metres) in front of which the
    side strands of a forward drape fall forward."""

    centre: tuple[float, float, float, float]
    side: tuple[float, float, float, float]
    combed_back: tuple[float, float, float, float]
    split_z: tuple[float, float]
    forward: tuple[float, float] = (0.2, 0.2)
    comb_back: float = 1.0


# Per generator version. v3: v2 left tips in front of the body below the chin about a
# third as common as in a real collection (docs/TRAINING.md), so long hair falls behind
# less often, and a forward drape takes more of the side hair. v4: v3's forward-draping
# strands still left the head combed backward and mostly hung behind the shoulders, so
# they keep less of that combing and fall forward a little more. These tables (and
# CURLS_TAKE_LENGTH_FROM below) are all a version changes, so an older version's datasets
# are made again exactly (a test holds v2's test split to its styles).
DRAPES_BY_GENERATOR = {
    2: Drapes((0.40, 0.35, 0.20, 0.05), (0.30, 0.25, 0.30, 0.15), (0.65, 0.20, 0.10, 0.05),
              (-0.07, 0.02)),
    3: Drapes((0.25, 0.45, 0.20, 0.10), (0.20, 0.30, 0.35, 0.15), (0.50, 0.30, 0.10, 0.10),
              (-0.10, 0.02)),
    4: Drapes((0.25, 0.45, 0.20, 0.10), (0.20, 0.30, 0.35, 0.15), (0.50, 0.30, 0.10, 0.10),
              (-0.10, 0.02), forward=(0.2, 0.35), comb_back=0.3),
}  # fmt: skip
# v5 keeps v4's drapes and changes what a curly strand's length means: up to v4 a curl was
# added on top of a strand grown to the class length, so the curled strand was 1.5–2.4
# times longer than its class (its arc length: SPEC §8 classes by the strands' length) and
# reached as far as a straight one; from v5 the curl takes its length from the strand, as
# curly hair does (it reaches less far than the same hair combed straight).
DRAPES_BY_GENERATOR[5] = DRAPES_BY_GENERATOR[4]
CURLS_TAKE_LENGTH_FROM = 5
GENERATOR = 5  # the latest; `training.synth --generator` picks another


def class_index(length: str, curly: bool) -> int:
    """Index into CLASSES."""
    return 2 * LENGTHS.index(length) + int(curly)


@dataclass(frozen=True)
class Style:
    """The parameters of one procedural hairstyle. Lengths in metres, angles in radians.

    class_id : index into CLASSES
    max_length : length of the longest strand (before curling; with `curls_take_length`
        its arc length, curls included)
    nape_short, front_short : how much shorter strands are at the nape / the front (0–1)
    part_x : x of the parting, metres; part_strength 0 combs everything back
    comb_side, comb_back, comb_forward : weights of the combing directions
    lift : how steeply strands leave the scalp (0 flat, 1 along the normal)
    stiffness : arc length before gravity takes over
    bend : arc length over which a strand turns toward its target direction
    volume : largest extra distance of a strand layer from the bust
    bangs : strands at the front hairline fall forward; bang_length caps them
    drape : where hair that reaches the shoulders falls: DRAPE_BEHIND (all down the back),
        DRAPE_FRONT (the side hair in front of both shoulders), DRAPE_SPLIT (in front on
        the `drape_side` only), DRAPE_SHOULDER (all of it swept over one shoulder)
    drape_side : +1 or −1, the side (sign of x) of DRAPE_SPLIT and DRAPE_SHOULDER
    drape_split : root z, metres, in front of which side strands drape forward
    tuck : the hair at the temples is tucked behind the ears
    taper : how much shorter the sides and the nape are than the top (short cuts, 0–1)
    fringe_side : sideways sweep of the fringe, −1 (toward −x) … 1 (toward +x)
    clumps, clump_strength : number of clumps, pull toward the clump (0–1)
    curl_kind : 0 straight, 1 waves (planar), 2 curls (helix)
    curl_radius, curl_period, curl_start : curl size, pitch, and unwound length at the root
    noise : per-strand direction randomness
    drape_forward : forward pull on the strands that fall in front (gravity's z, y is −1)
    drape_comb_back : share of the backward combing that those strands keep
    curls_take_length : a curled strand is as long as a straight one would be (its curls
        shorten its reach), not longer (generator v5 on)
    """

    class_id: int
    max_length: float
    nape_short: float
    front_short: float
    part_x: float
    part_strength: float
    comb_side: float
    comb_back: float
    comb_forward: float
    lift: float
    stiffness: float
    bend: float
    volume: float
    bangs: bool
    bang_length: float
    drape: int
    drape_side: int
    drape_split: float
    tuck: bool
    taper: float
    fringe_side: float
    clumps: int
    clump_strength: float
    curl_kind: int
    curl_radius: float
    curl_period: float
    curl_start: float
    noise: float
    drape_forward: float = 0.2
    drape_comb_back: float = 1.0
    curls_take_length: bool = False

    @property
    def name(self) -> str:
        return CLASSES[self.class_id]

    @property
    def curly(self) -> bool:
        return self.class_id % 2 == 1

    def as_dict(self) -> dict:
        return asdict(self)


def random_class(rng: np.random.Generator) -> int:
    """A class index drawn with CLASS_WEIGHTS."""
    return int(rng.choice(len(CLASSES), p=CLASS_WEIGHTS / CLASS_WEIGHTS.sum()))


def random_style(
    rng: np.random.Generator, class_id: int | None = None, generator: int = GENERATOR
) -> Style:
    """Draw the parameters of a hairstyle of the given (or a random) class, as generator
    version `generator` draws them."""
    drapes = DRAPES_BY_GENERATOR[generator]
    if class_id is None:
        class_id = random_class(rng)
    length_name = LENGTHS[class_id // 2]
    curly = class_id % 2 == 1
    lo, hi = LENGTH_RANGES[length_name]
    max_length = float(rng.uniform(lo, hi))
    short = max_length < 0.15

    u = rng.uniform
    part_kind = rng.choice(3, p=[0.35, 0.45, 0.2])  # centre, side, combed back
    part_x = 0.0 if part_kind == 0 else float(rng.choice([-1, 1]) * u(0.02, 0.05))
    part_strength = 0.0 if part_kind == 2 else float(u(0.6, 1.0))

    if curly:
        curl_kind = int(rng.choice([1, 2], p=[0.4, 0.6]))
        if max_length < 0.05:
            radius, period = u(0.002, 0.004), u(0.008, 0.015)
        else:
            radius, period = u(0.005, 0.03), u(0.01, 0.06)
        # 100 points must resolve the curl: at least ~6 points per period
        period = max(period, 6.0 * max_length / 99.0 * 1.3)
        radius = min(radius, 0.45 * period)
    else:
        curl_kind, radius, period = 0, 0.0, 0.05

    # Long hair: the parting decides where it falls. A side parting sends the heavy side
    # (away from the parting) forward more often, or the whole of it over one shoulder.
    heavy = -int(np.sign(part_x)) if part_x != 0 else int(rng.choice([-1, 1]))
    drape_p = (drapes.centre, drapes.side, drapes.combed_back)[part_kind]
    drape = int(rng.choice(4, p=drape_p)) if max_length >= 0.22 else DRAPE_BEHIND
    drape_side = heavy if rng.uniform() < 0.8 else -heavy
    if drape == DRAPE_SHOULDER:
        # everything combs toward the shoulder it falls over: a parting beyond the far side
        part_x, part_strength = float(-drape_side * 0.12), float(u(0.7, 1.0))

    bangs = bool(u() < (0.30 if short else 0.35))
    if short:
        # short cuts lie on the scalp: little lift and volume, the sides and nape tapered
        lift = u(0.25, 0.5) if max_length < 0.05 else u(0.02, 0.2)
        volume = u(0.001, 0.006) if not curly else u(0.003, 0.012)
        # gravity wins early, so the push-out of the head lays strands along the scalp
        stiffness = u(0.01, 0.05)
        taper = u(0.2, 0.8)
        nape_short = u(0.2, 0.7)
        bang_length = min(max_length, u(0.03, 0.10))
    else:
        lift = u(0.05, 0.4)
        volume = u(0.003, 0.02) if not curly else u(0.008, 0.03)
        stiffness = u(0.02, 0.10)
        taper = u(0.0, 0.25) if max_length < 0.3 else 0.0
        nape_short = u(0.0, 0.6)
        bang_length = u(0.06, 0.16)
    fringe_side = float(rng.choice([0.0, 1.0, -1.0], p=[0.5, 0.25, 0.25]) * u(0.4, 1.0))
    return Style(
        class_id=class_id,
        max_length=max_length,
        nape_short=float(nape_short),
        front_short=float(u(0.0, 0.5)),
        part_x=part_x,
        part_strength=part_strength,
        comb_side=float(u(0.3, 1.0)),
        comb_back=float(u(0.2, 1.0) if part_kind != 2 else u(0.8, 1.2)),
        comb_forward=float(u(0.0, 0.3)),
        lift=float(lift),
        stiffness=float(stiffness),
        bend=float(u(0.01, 0.04)),
        # layers stand off the scalp by at most a quarter of the length (a buzz cut is flat)
        volume=float(min(volume, 0.25 * max_length)),
        bangs=bangs,
        bang_length=float(bang_length),
        drape=drape,
        drape_side=int(drape_side),
        drape_split=float(u(*drapes.split_z)),
        tuck=bool(u() < (0.25 if max_length >= 0.12 else 0.0)),
        taper=float(taper),
        fringe_side=fringe_side,
        clumps=int(rng.integers(30, 200)),
        # clumps pull strands together by up to a few cm: weaker on short hair, where
        # that would stretch strands beyond their length
        clump_strength=float(
            (u(0.1, 0.6) if not curly else u(0.3, 0.8)) * min(1.0, max_length / 0.25)
        ),
        curl_kind=curl_kind,
        curl_radius=float(radius),
        curl_period=float(period),
        curl_start=float(u(0.01, 0.06) if max_length > 0.05 else 0.005),
        noise=float(u(0.02, 0.12)),
        # drawn last, and only when it is a range: older versions' streams stay as they were
        drape_forward=float(u(*drapes.forward) if np.ptp(drapes.forward) else drapes.forward[0]),
        drape_comb_back=drapes.comb_back,
        curls_take_length=generator >= CURLS_TAKE_LENGTH_FROM,  # no draw: v4's streams
    )
