"""The Blender add-on in Debian's blender, background mode, without a service: the hair
Curves and its groom attributes from a saved GLB answer, Blender's glTF importer on a GLB,
the add-on's USD reader on a USD (tools/blender/check.py). The live-service run is
.ci/blender-check.sh. Skipped, saying why, where blender is not installed."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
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

pytestmark = pytest.mark.skipif(
    BLENDER is None,
    reason="blender not installed: `apt-get install blender` (Debian) or run .ci/blender-check.sh",
)


def run_check(*args: str) -> subprocess.CompletedProcess:
    """tools/blender/check.py in background Blender with these arguments."""
    script = str(ROOT / "tools/blender/check.py")
    command = [BLENDER, "-b", "--factory-startup", "--python-exit-code", "1", "--python", script]
    return subprocess.run([*command, "--", *args], capture_output=True, text=True, timeout=300)


def test_addon_builds_hair_and_imports(tmp_path):
    pxr = pytest.importorskip("pxr")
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
    run = run_check(
        "--answer", str(tmp_path / "answer.glb"), "--strands", str(n),
        "--glb", str(tmp_path / "hair.glb"),
        "--usd", str(tmp_path / "hair.usdc"), "--usd-strands", "300",
        "--site", site, "--out", str(tmp_path),
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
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


def test_alembic_round_trip_or_reason(tmp_path):
    """Alembic needs a Blender built with it (Debian's 3.4.1 is not): skip, saying so."""
    probe = subprocess.run(
        [
            BLENDER,
            "-b",
            "--factory-startup",
            "--python-expr",
            "import bpy; print('ALEMBIC', bool(bpy.app.build_options.alembic))",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if "ALEMBIC False" in probe.stdout:
        pytest.skip(
            "this blender is built without Alembic (Debian's package): .abc export "
            "and read-back cannot be checked here"
        )
    assert "ALEMBIC True" in probe.stdout, probe.stdout[-2000:]
    n = 400
    grid = GridCache(Bust(), grid_scalp())(n)
    groom = Groom.of(grid.root_uv(), grid.guides())
    (tmp_path / "answer.glb").write_bytes(
        gltf.dumps(make_strands(n, 100), bust_mesh=Bust().mesh(), groom=groom)
    )
    run = run_check(
        "--answer", str(tmp_path / "answer.glb"), "--strands", str(n), "--out", str(tmp_path)
    )
    assert run.returncode == 0, run.stdout[-3000:]
    checks = json.loads((tmp_path / "results.json").read_text())["checks"]
    assert checks["alembic_count"]["ok"] and checks["alembic_groom_attributes"]["ok"]
