"""USC-HairSalon `.data`: layout, round trips, corrupt files, speed."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from hairnet.formats import usc_data

from .conftest import assert_refused, assert_same_strands, make_strands


def handmade(strands: list[list[tuple[float, float, float]]]) -> bytes:
    """The layout of SPEC §7 written with struct, independent of the module."""
    out = struct.pack("<i", len(strands))
    for s in strands:
        out += struct.pack("<i", len(s))
        for x, y, z in s:
            out += struct.pack("<3f", x, y, z)
    return out


def test_layout_matches_the_spec():
    strands = [[(0.5, 1.75, -0.25), (0.5, 1.5, -0.25)], [(0.125, 1.875, 0.0)]]
    expected = handmade(strands)
    arrays = [np.array(s, np.float32) for s in strands]
    assert usc_data.dumps(arrays) == expected
    assert_same_strands(usc_data.loads(expected), arrays)


def test_dense_round_trip(strands):
    data = usc_data.dumps(strands)
    n, p, _ = strands.shape
    assert len(data) == 4 * (1 + n * (1 + 3 * p))
    out = usc_data.loads(data)
    assert_same_strands(out, strands)
    np.testing.assert_array_equal(np.stack(out), strands)


def test_ragged_round_trip_with_bald_roots(ragged):
    data = usc_data.dumps(ragged)
    out = usc_data.loads(data)
    assert [len(s) for s in out] == [100, 1, 2, 37, 1, 150, 5]
    assert_same_strands(out, ragged)
    # a bald root is a strand of one point
    assert struct.unpack_from("<i", data, 4 + 4 + 12 * 100)[0] == 1


def test_empty_and_zero_point_strands():
    assert usc_data.dumps([]) == b"\0\0\0\0"
    assert usc_data.loads(b"\0\0\0\0") == []
    zero = np.zeros((0, 3), np.float32)
    out = usc_data.loads(usc_data.dumps([zero, np.ones((2, 3), np.float32)]))
    assert [s.shape for s in out] == [(0, 3), (2, 3)]


def test_read_write(tmp_path, ragged):
    path = tmp_path / "hair.data"
    usc_data.write(path, ragged)
    assert path.stat().st_size == 4 + 4 * len(ragged) + 12 * sum(len(s) for s in ragged)
    assert_same_strands(usc_data.read(path), ragged)


def test_dumps_rejects_bad_input():
    with pytest.raises(ValueError, match=r"shape \(p, 3\)"):
        usc_data.dumps([np.zeros((4, 2))])
    with pytest.raises(ValueError, match="NaN or infinite"):
        usc_data.dumps([np.array([[0.0, np.nan, 0.0]])])


def corrupt_cases() -> dict[str, tuple[bytes, str]]:
    good = usc_data.dumps(make_strands(3, 10))
    nan = bytearray(good)
    nan[8:12] = struct.pack("<f", float("nan"))
    bad_point_count = bytearray(good)
    bad_point_count[4 + 4 + 120 : 4 + 4 + 124] = struct.pack("<i", -5)
    huge_point_count = bytearray(good)
    huge_point_count[4:8] = struct.pack("<i", 2**31 - 1)
    return {
        "empty": (b"", "too short"),
        "two bytes": (b"\x01\x00", "too short"),
        "not words": (good[:-3], "not a multiple of 4"),
        "negative strand count": (struct.pack("<i", -1), "negative"),
        "huge strand count": (struct.pack("<i", 2**31 - 1) + good[4:], "strand count"),
        "truncated": (good[:-12], "truncated"),
        "truncated header": (good[:4] + good[4 : 4 + 4 + 120], "truncated"),
        "trailing bytes": (good + b"\0" * 8, "trailing"),
        "negative point count": (bytes(bad_point_count), "negative point count"),
        "huge point count": (bytes(huge_point_count), "truncated"),
        "nan": (bytes(nan), "NaN"),
    }


@pytest.mark.parametrize("case", sorted(corrupt_cases()))
def test_corrupt_data_is_refused(case):
    assert_refused(usc_data.loads, *corrupt_cases()[case])


def test_real_sized_files_round_trip():
    """10 K strands × 100 points (12 MB), dense and ragged, every point back in place."""
    dense = make_strands(10_000, 100, seed=3)
    ragged = [s[: 1 + (i * 37) % 100] for i, s in enumerate(dense)]
    for strands in (dense, ragged):
        out = usc_data.loads(usc_data.dumps(strands))
        assert len(out) == 10_000
        assert [len(s) for s in out] == [len(s) for s in strands]
        np.testing.assert_array_equal(np.concatenate(out), np.concatenate(strands))
