"""Suite-wide: every USD layer a test makes passes `usdchecker` (tests/usdcheck.py)."""

from __future__ import annotations

import dataclasses
import functools

import pytest


@pytest.fixture(autouse=True, scope="session")
def _usdchecker_on_every_usd():
    """Wrap `hairnet.formats.usd.dumps` (module and registry) so that each layer it returns
    is checked; a USD that fails fails the test that made it. The runtime copies the
    registry when a model loads, so the wrapper is in place before any service starts."""
    from hairnet import formats
    from hairnet.formats import usd

    from .usdcheck import usdcheck

    original = usd.dumps

    @functools.wraps(original)
    def checked(*args, **kwargs):
        data = original(*args, **kwargs)
        problems = usdcheck(data)
        assert not problems, f"usdchecker: {problems}"
        return data

    usd.dumps = checked
    saved = formats.FORMATS["usd"]
    formats.FORMATS["usd"] = dataclasses.replace(saved, dumps=checked)
    yield
    usd.dumps = original
    formats.FORMATS["usd"] = saved
