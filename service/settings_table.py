"""The settings table of the README and docs/SERVICE.md, generated from the `Settings`
fields: `python -m service.settings_table` prints it."""

from __future__ import annotations

import os
from pathlib import Path

from .settings import ROOT, Settings


def settings_table() -> str:
    """A Markdown table of every setting: variable, default, meaning."""
    rows = ["| variable | default | meaning |", "|---|---|---|"]
    for name, field in Settings.model_fields.items():
        if field.default_factory is not None:
            default = "cores" if name == "workers" else "(empty)"
        else:
            default = field.default
            if isinstance(default, Path):
                default = os.path.relpath(default, ROOT)
        rows.append(f"| `HAIRNET_{name.upper()}` | `{default}` | {field.description} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(settings_table())
