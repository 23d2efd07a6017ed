"""The Blender add-on in Debian's blender, background mode, without a service: the hair
Curves and its groom attributes from a saved GLB answer, Blender's glTF importer on a GLB,
the add-on's USD reader on a USD, the Alembic groom writer (tools/blender/check.py). The
live-service run, also in PyPI's bpy, is .ci/blender-check.sh. Skipped, saying why, where
blender or the Alembic library (alembic3d, which .ci/blender-check.sh installs into
build/abc-site) is not there."""

from __future__ import annotations

import array
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hairnet.bust import Bust
from hairnet.formats import gltf, usd
from hairnet.formats.groom import Groom
from hairnet.scalp import grid_scalp
from service.reconstruct.density import GridCache

from ..formats.conftest import make_strands

ROOT = Path(__file__).resolve().parents[2]
BLENDER = shutil.which("blender")
# alembic3d for Debian's blender's Python, installed by .ci/blender-check.sh
ABC_SITE = Path(os.environ.get("HAIRNET_ABC_SITE", ROOT / "build/abc-site"))
HAS_ABC_SITE = (ABC_SITE / "alembic3d.libs").is_dir()
NO_ABC_SITE = f"no alembic3d in {ABC_SITE}: .ci/blender-check.sh installs it (HAIRNET_ABC_SITE)"

needs_blender = pytest.mark.skipif(
    BLENDER is None,
    reason="blender not installed: `apt-get install blender` (Debian) or run .ci/blender-check.sh",
)


def run_check(*args: str) -> subprocess.CompletedProcess:
    """tools/blender/check.py in background Blender with these arguments."""
    script = str(ROOT / "tools/blender/check.py")
    command = [BLENDER, "-b", "--factory-startup", "--python-exit-code", "1", "--python", script]
    return subprocess.run([*command, "--", *args], capture_output=True, text=True, timeout=300)


@needs_blender
def test_addon_builds_hair_and_imports(tmp_path):
    import pxr

    n = 1500
    grid = GridCache(Bust(), grid_scalp())(n)
    strands = make_strands(n, 100)
    groom = Groom.of(grid.root_uv(), grid.guides())
    (tmp_path / "answer.glb").write_bytes(gltf.dumps(strands, bust_mesh=Bust().mesh(), groom=groom))
    (tmp_path / "hair.glb").write_bytes(
        gltf.dumps(strands[:300], groom=Groom.of(grid.root_uv()[:300], grid.guides()[:300]))
    )
    (tmp_path / "hair.usdc").write_bytes(
        usd.dumps(strands[:300], groom=Groom.of(grid.root_uv()[:300], grid.guides()[:300]))
    )
    site = os.path.dirname(os.path.dirname(pxr.__file__))
    abc = ["--abc-site", str(ABC_SITE)] if HAS_ABC_SITE else []
    run = run_check(
        "--answer", str(tmp_path / "answer.glb"), "--strands", str(n),
        "--glb", str(tmp_path / "hair.glb"),
        "--usd", str(tmp_path / "hair.usdc"), "--usd-strands", "300",
        "--site", site, *abc, "--out", str(tmp_path),
    )  # fmt: skip
    # 77: passed, but Alembic skipped (neither Blender's nor a library): said, not passed
    assert run.returncode == (0 if HAS_ABC_SITE else 77), run.stdout[-3000:] + run.stderr[-2000:]
    results = json.loads((tmp_path / "results.json").read_text())
    failed = {k: v for k, v in results["checks"].items() if not v["ok"]}
    assert not failed
    checks = results["checks"]
    assert checks["curve_count"]["detail"] == f"{n} curves (asked {n})"
    assert checks["guides"]["detail"] == f"{int(groom.guide.sum())} guides of {n}"
    assert checks["glb_strands"]["detail"] == "300 connected strands"
    assert checks["usd_curve_count"]["ok"]
    # what could not be checked is said, never counted as passed
    for name, why in results["not_checked"].items():
        assert name not in checks and why
    assert set(results["skipped"]) == (set() if HAS_ABC_SITE else {"alembic"})
    assert checks["alembic_absent_reported"]["ok"]  # Debian's: no exporter of its own, said


@needs_blender
@pytest.mark.skipif(not HAS_ABC_SITE, reason=NO_ABC_SITE)
def test_alembic_groom_round_trip(tmp_path):
    """The panel's Export Alembic in Debian's blender (no Alembic of its own) with the
    alembic3d groom writer, read back with alembic3d: curves, points, groom_* attributes."""
    n = 400
    grid = GridCache(Bust(), grid_scalp())(n)
    groom = Groom.of(grid.root_uv(), grid.guides())
    (tmp_path / "answer.glb").write_bytes(
        gltf.dumps(make_strands(n, 100), bust_mesh=Bust().mesh(), groom=groom)
    )
    run = run_check(
        "--answer", str(tmp_path / "answer.glb"), "--strands", str(n),
        "--abc-site", str(ABC_SITE), "--out", str(tmp_path),
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-3000:]
    results = json.loads((tmp_path / "results.json").read_text())
    checks = results["checks"]
    assert not [k for k, v in checks.items() if not v["ok"]]
    for name in ("count", "points", "positions", "root_uv", "width", "guides", "ids", "version"):
        assert "alembic_" + name in checks
    assert "alembic_moved" in checks
    assert checks["alembic_count"]["detail"] == f"{n} curves read back (asked {n})"
    assert checks["alembic_guides"]["detail"] == f"uni, {int(groom.guide.sum())} guides of {n}"
    assert results["alembic"]["library"] == "alembic3d"


def _abc_module():
    """tools/blender/hairnet_blender/abc.py without Blender (it needs no bpy)."""
    path = ROOT / "tools/blender/hairnet_blender/abc.py"
    spec = importlib.util.spec_from_file_location("hairnet_blender_abc", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look themselves up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.skipif(
    not HAS_ABC_SITE or sys.version_info[:2] != (3, 11),
    reason=NO_ABC_SITE + " (built for Python 3.11)",
)
def test_alembic_writer_uneven_curves(tmp_path):
    """The writer alone, on curves of different lengths (an artist's edit): every value
    back where it was written, scopes as Unreal's groom schema has them."""
    abc = _abc_module()
    lib = abc.library(str(ABC_SITE))
    assert lib is not None
    counts = [2, 5, 3, 7]
    m = sum(counts)
    points = array.array("f", (0.001 * i for i in range(3 * m)))
    width = array.array("f", (1e-4 - 1e-6 * i for i in range(m)))
    uv = array.array("f", [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8])
    guide, ids = array.array("i", [1, 0, 0, 1]), array.array("i", [7, 8, 9, 10])
    groom = abc.Groom(points, array.array("i", counts), width, uv, guide, ids)
    path = str(tmp_path / "uneven.abc")
    abc.write(path, groom, lib, "my hair.001")
    back = abc.read_back(path, lib)
    assert (back.curves, back.points) == (4, m)
    assert back.positions == pytest.approx(list(points))
    p = back.params
    assert p["groom_width"][0] == "vtx" and p["groom_width"][1] == pytest.approx(list(width))
    assert p["groom_root_uv"][0] == "uni"
    assert [c for v in p["groom_root_uv"][1] for c in v] == pytest.approx(list(uv))
    assert p["groom_guide"] == ("uni", [1, 0, 0, 1])
    assert p["groom_id"] == ("uni", [7, 8, 9, 10])
    assert p["groom_version_major"] == ("con", [1]) and p["groom_version_minor"] == ("con", [4])
    assert sorted(p) == sorted(groom.attribute_names())
