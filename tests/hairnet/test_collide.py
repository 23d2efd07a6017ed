"""hairnet.collide: the compiled point tests agree with Bust.inside / Bust.push_out."""

from __future__ import annotations

import numpy as np

from hairnet.bust import Bust
from hairnet.collide import colliders, outside, push_inside, push_rows

BUST = Bust()


def test_outside_and_push_inside_match_the_bust():
    rng = np.random.default_rng(2)
    pts = rng.normal([0, 1.6, 0], [0.1, 0.2, 0.1], (500, 3))
    col = colliders(BUST.ellipsoids)
    out = np.array([outside(*q, col, 0.002) for q in pts])
    np.testing.assert_array_equal(~out, BUST.inside(pts, 0.002))
    assert 0.2 < (~out).mean() < 0.8  # both cases are exercised
    pushed = np.array(
        [q if o else push_inside(*q, col, 0.002, 16) for q, o in zip(pts, out, strict=True)]
    )
    np.testing.assert_allclose(pushed, BUST.push_out(pts, 0.002), atol=1e-12)
    assert not BUST.inside(pushed, 0.002 - 1e-9).any()


def test_push_rows_matches_the_point_by_point_push():
    rng = np.random.default_rng(3)
    rows = rng.normal([0, 1.6, 0], [0.1, 0.2, 0.1], (300, 3)).T.copy()  # (3, p)
    col = colliders(BUST.ellipsoids)
    pushed = rows.copy()
    push_rows(pushed, col, 0.002, 1, np.empty(rows.shape[1]))
    np.testing.assert_array_equal(pushed[:, 0], rows[:, 0])  # point 0 is left alone
    want = BUST.push_out(rows.T[1:], 0.002)
    np.testing.assert_allclose(pushed.T[1:], want, atol=1e-12)
    assert BUST.inside(rows.T[1:], 0.002).mean() > 0.2  # the test moves points
