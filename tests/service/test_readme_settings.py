"""The README and docs/SERVICE.md carry the settings table generated from `Settings`, whole."""

from __future__ import annotations

from pathlib import Path

import pytest

from service.settings_table import settings_table

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("doc", ["README.md", "docs/SERVICE.md"])
def test_doc_has_the_generated_settings_table(doc):
    # a changed default, description or new setting must be regenerated into both
    # documents: `python -m service.settings_table`
    assert settings_table() in (ROOT / doc).read_text(), (
        f"{doc}'s settings table differs from `python -m service.settings_table`"
    )
