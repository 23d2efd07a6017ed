"""The shipped model is in the repo, and its card describes those very files."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from hairnet.model_folder import FILES

MODEL = Path(__file__).resolve().parents[2] / "models" / "hairnet-v1"


def test_the_model_ships_with_the_repo():
    for name in (*FILES, "MODEL_CARD.md"):
        assert (MODEL / name).is_file(), f"models/hairnet-v1/{name} is missing"


def test_model_json_hashes_match_the_files():
    info = json.loads((MODEL / "model.json").read_text())
    for name, digest in info["files"].items():
        assert hashlib.sha256((MODEL / name).read_bytes()).hexdigest() == digest, name


def test_the_card_names_the_version_and_the_measured_errors():
    info = json.loads((MODEL / "model.json").read_text())
    card = (MODEL / "MODEL_CARD.md").read_text()
    assert info["version"] in card
    assert "nearest neighbour" in card and "visible pos. MSE" in card
    assert str(info["training"]["step"]) in card
    if "view_head" in info:  # written by training.view_head, which the card must show
        assert "## The view head" in card
        assert f"{info['view_head']['samples']} views" in card
    # the service answers mirror-averaged by default: the card measures that answer too
    assert "| HairNet, mirror-averaged |" in card


def test_the_card_shows_its_answers_beside_the_truth():
    """`make card` draws the answers (training.answer_montage) and the card links them."""
    assert (MODEL / "answers.png").is_file(), "models/hairnet-v1/answers.png is missing"
    assert "](answers.png)" in (MODEL / "MODEL_CARD.md").read_text()
