"""Each format carries the options its writer takes; export supplies them by name."""

from __future__ import annotations

import inspect

import pytest

from hairnet.formats import FORMATS
from service.answers.strand_files import OPTIONS


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_every_option_is_known_and_taken_by_the_writer(fmt):
    f = FORMATS[fmt]
    params = inspect.signature(f.dumps).parameters
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    for name in f.options:
        assert name in OPTIONS
        assert takes_any or name in params, f"{fmt}.dumps takes no {name}"


def test_the_registry_names_the_options_that_used_to_be_branches():
    assert FORMATS["npz"].options == ("roots", "latent")
    assert FORMATS["glb"].options == FORMATS["usd"].options == ("bust_mesh", "groom")
    assert FORMATS["data"].options == FORMATS["hair"].options == ()
