"""Cem Yuksel `.hair`: header layout, optional arrays, round trips, corrupt files."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from hairnet.formats import cem_hair

from .conftest import assert_refused, assert_same_strands, make_strands


def header(data: bytes) -> dict:
    """The 128-byte header, decoded with struct independently of the module."""
    magic, n, points, flags, segments, thick, transp = struct.unpack_from("<4s4I2f", data)
    color = struct.unpack_from("<3f", data, 28)
    info = data[40:128].split(b"\0", 1)[0].decode()
    return dict(
        magic=magic, n=n, points=points, flags=flags, segments=segments,
        thickness=thick, transparency=transp, color=color, info=info,
    )  # fmt: skip


def handmade(strands, flags: int, default_segments: int = 0) -> bytes:
    """A file written with struct: header, optional segments array, points."""
    total = sum(len(s) for s in strands)
    out = struct.pack("<4s4I2f3f", b"HAIR", len(strands), total, flags, default_segments,
                      1.0, 0.0, 0.1, 0.2, 0.3)  # fmt: skip
    out += b"handmade".ljust(88, b"\0")
    if flags & 1:
        out += struct.pack(f"<{len(strands)}H", *(len(s) - 1 for s in strands))
    for s in strands:
        for x, y, z in s:
            out += struct.pack("<3f", x, y, z)
    return out


def test_header_and_layout(ragged):
    data = cem_hair.dumps(ragged, info="test file")
    h = header(data)
    total = sum(len(s) for s in ragged)
    assert h["magic"] == b"HAIR"
    assert (h["n"], h["points"], h["flags"]) == (7, total, 0b11)
    assert h["info"] == "test file"
    assert len(data) == 128 + 2 * 7 + 12 * total
    segments = struct.unpack_from("<7H", data, 128)
    assert segments == (99, 0, 1, 36, 0, 149, 4)  # a bald root has 0 segments
    assert struct.unpack_from("<3f", data, 128 + 14) == tuple(ragged[0][0].tolist())


def test_round_trips(strands, ragged):
    assert_same_strands(cem_hair.loads(cem_hair.dumps(strands)), strands)
    out = cem_hair.loads(cem_hair.dumps(ragged))
    assert [len(s) for s in out] == [100, 1, 2, 37, 1, 150, 5]
    assert_same_strands(out, ragged)


def test_reads_handmade_files_with_and_without_segments():
    strands = [[(0.0, 1.0, 2.0), (0.5, 1.5, 2.5)], [(3.0, 4.0, 5.0)]]
    arrays = [np.array(s, np.float32) for s in strands]
    assert_same_strands(cem_hair.loads(handmade(strands, flags=0b11)), arrays)
    # no segments array: every strand has the header's default segments (here 1 → 2 points)
    uniform = [[(0.0, 1.0, 2.0), (0.5, 1.5, 2.5)], [(3.0, 4.0, 5.0), (6.0, 7.0, 8.0)]]
    parsed = cem_hair.parse(handmade(uniform, flags=0b10, default_segments=1))
    assert_same_strands(parsed.strands, [np.array(s, np.float32) for s in uniform])
    assert parsed.info == "handmade"
    assert parsed.thickness is None and parsed.default_thickness == 1.0
    np.testing.assert_allclose(parsed.default_color, [0.1, 0.2, 0.3], rtol=1e-6)


def test_optional_arrays_round_trip(ragged):
    total = sum(len(s) for s in ragged)
    thickness = [np.linspace(1e-4, 2e-5, len(s)) for s in ragged]
    colors = np.random.default_rng(0).random((total, 3))
    data = cem_hair.dumps(ragged, thickness=thickness, transparency=0.25, colors=colors)
    h = header(data)
    assert h["flags"] == 0b10111  # segments, points, thickness, colour; transparency default
    assert h["transparency"] == 0.25
    assert len(data) == 128 + 2 * 7 + 12 * total + 4 * total + 12 * total
    parsed = cem_hair.parse(data)
    assert_same_strands(parsed.strands, ragged)
    np.testing.assert_array_equal(parsed.thickness, np.concatenate(thickness).astype(np.float32))
    np.testing.assert_array_equal(parsed.colors, colors.astype(np.float32))
    assert parsed.transparency is None and parsed.default_transparency == 0.25


def test_scalar_thickness_and_colour_go_to_the_header(strands):
    data = cem_hair.dumps(strands, thickness=5e-5, colors=(0.5, 0.25, 0.125))
    h = header(data)
    assert h["flags"] == 0b11
    assert h["thickness"] == pytest.approx(5e-5)
    assert h["color"] == (0.5, 0.25, 0.125)


def test_long_info_is_cut_on_a_character_boundary():
    info = "é" * 100  # 200 UTF-8 bytes
    parsed = cem_hair.parse(cem_hair.dumps(make_strands(1, 2), info=info))
    assert parsed.info == "é" * 43  # 86 bytes: 87 would split a character


def test_dumps_rejects_what_the_format_cannot_hold(ragged):
    with pytest.raises(ValueError, match="0 points"):
        cem_hair.dumps([np.zeros((0, 3), np.float32)])
    with pytest.raises(ValueError, match="65,536"):
        cem_hair.dumps([np.zeros((65_537, 3), np.float32)])
    with pytest.raises(ValueError, match="thickness has 3 values"):
        cem_hair.dumps(ragged, thickness=[1.0, 2.0, 3.0])


def corrupt_cases() -> dict[str, tuple[bytes, str]]:
    good = cem_hair.dumps(make_strands(3, 10))
    flags_at = 12

    def patch(offset: int, fmt: str, *values) -> bytes:
        out = bytearray(good)
        struct.pack_into(fmt, out, offset, *values)
        return bytes(out)

    return {
        "short": (good[:100], "too short"),
        "magic": (b"RIAH" + good[4:], "magic"),
        "truncated": (good[:-1], "truncated"),
        "trailing": (good + b"\0\0\0\0", "trailing"),
        "huge strand count": (patch(4, "<I", 2**32 - 1), "truncated"),
        "huge point count": (patch(8, "<I", 2**32 - 1), "truncated"),
        "unknown flags": (patch(flags_at, "<I", 0b100011), "unknown flag"),
        "no points": (patch(flags_at, "<I", 0b1), "no points"),
        "segments sum": (patch(128, "<H", 3), "mismatch"),
        "nan": (patch(128 + 6, "<f", float("nan")), "NaN"),
    }


@pytest.mark.parametrize("case", sorted(corrupt_cases()))
def test_corrupt_data_is_refused(case):
    assert_refused(cem_hair.loads, *corrupt_cases()[case])


def test_default_segments_must_match_point_count():
    data = handmade(
        [[(0, 0, 0), (1, 1, 1)], [(2, 2, 2), (3, 3, 3)]], flags=0b10, default_segments=0
    )
    assert_refused(cem_hair.loads, data, "default segments")


def test_read_write(tmp_path, ragged):
    path = tmp_path / "hair.hair"
    cem_hair.write(path, ragged, info="file")
    assert_same_strands(cem_hair.read(path), ragged)
