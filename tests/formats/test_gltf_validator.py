"""The Khronos glTF validator (npm `gltf-validator`) accepts our GLB: 0 errors, 0 warnings.

Needs node and `npm ci --prefix tools/gltf-validator`; skipped otherwise.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hairnet.bust import Bust
from hairnet.formats import gltf

from .conftest import make_strands

TOOL = Path(__file__).resolve().parents[2] / "tools" / "gltf-validator"
NODE = shutil.which("node")

pytestmark = [
    pytest.mark.skipif(NODE is None, reason="node not found: install Node.js to run"),
    pytest.mark.skipif(
        not (TOOL / "node_modules" / "gltf-validator").is_dir(),
        reason="validator not installed: run `npm ci --prefix tools/gltf-validator`",
    ),
]


def validate(path: Path) -> tuple[int, dict]:
    run = subprocess.run(
        [NODE, str(TOOL / "validate.mjs"), str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode in (0, 1), run.stderr
    return run.returncode, json.loads(run.stdout)


def test_hair_and_bust_glb_is_valid(tmp_path):
    strands = make_strands(50, 100)
    colors = np.random.default_rng(0).random((50, 3))
    path = tmp_path / "hair.glb"
    path.write_bytes(gltf.dumps(strands, bust_mesh=Bust().mesh(), colors=colors))
    rc, report = validate(path)
    assert report["errors"] == 0, report["messages"]
    assert report["warnings"] == 0, report["messages"]
    assert rc == 0


def test_validator_reports_errors(tmp_path):
    """The check can fail: a GLB whose POSITION max is wrong is an error."""
    data = bytearray(gltf.dumps(make_strands(5, 10)))
    text_end = 20 + int.from_bytes(data[12:16], "little")
    text = data[20:text_end].decode()
    start = text.index('"max":[') + len('"max":[')
    broken = text[:start] + "9" + text[start:]  # 0.1 → 90.1: no longer the true maximum
    broken += " " * (-len(broken) % 4)
    out = data[:12] + len(broken).to_bytes(4, "little") + data[16:20] + broken.encode()
    out += data[text_end:]
    out[8:12] = len(out).to_bytes(4, "little")
    path = tmp_path / "broken.glb"
    path.write_bytes(bytes(out))
    rc, report = validate(path)
    assert rc == 1 and report["errors"] >= 1
    assert any(m["code"] == "ACCESSOR_MAX_MISMATCH" for m in report["messages"])


def test_groom_glb_is_valid(tmp_path):
    """The `_GROOM_*` attributes keep the GLB valid: 0 errors, 0 warnings."""
    from hairnet.formats.groom import Groom

    n = 40
    rng = np.random.default_rng(1)
    groom = Groom.of(rng.random((n, 2)), np.arange(n) % 3 == 0, rng.random((n, 3)))
    path = tmp_path / "groom.glb"
    path.write_bytes(gltf.dumps(make_strands(n, 100), bust_mesh=Bust().mesh(), groom=groom))
    rc, report = validate(path)
    assert report["errors"] == 0, report["messages"]
    assert report["warnings"] == 0, report["messages"]
    assert rc == 0
