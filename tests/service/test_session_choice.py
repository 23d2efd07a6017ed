"""The one choice between the narrow and the wide session sets (`runs_wide`)."""

from __future__ import annotations

import pytest

from service.inference.model import WIDE_CELLS, runs_wide


@pytest.mark.parametrize(
    ("alone", "cells", "wide"),
    [
        (True, 0, True),  # a batch alone: every graph on the wide sessions
        (True, 1, True),
        (False, 0, False),  # beside another batch: encoder, decoder narrow
        (False, WIDE_CELLS, False),  # a strand decode up to the line stays narrow
        (False, WIDE_CELLS + 1, True),  # … and over it goes wide
        (True, WIDE_CELLS + 1, True),
    ],
)
def test_runs_wide(alone, cells, wide):
    assert runs_wide(alone, cells) is wide


def test_a_model_without_wide_sessions_runs_narrow(dev_model_dir):
    from service.inference.model import HairNetModel

    m = HairNetModel.load(dev_model_dir, intra_op_threads=1, wide_threads=1)
    assert m.wide is None
    for alone, cells in ((True, 0), (False, WIDE_CELLS + 1)):
        assert m._session("strand_decoder", alone, cells) is m.sessions["strand_decoder"]
    wide = HairNetModel.load(dev_model_dir, intra_op_threads=1, wide_threads=2)
    assert wide._session("encoder", True) is wide.wide["encoder"]
    assert wide._session("encoder", False) is wide.sessions["encoder"]
