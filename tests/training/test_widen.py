"""training.widen: a network grown wider computes what it did, and its copies can part."""

from __future__ import annotations

import pytest
import torch

from hairnet.model_folder import IMAGE_SHAPE
from training.model import HairNet, ModelConfig
from training.widen import can_widen, widen

SMALL = ModelConfig(image_size=64, width=0.125, z_dim=32, feature_channels=16, mlp_hidden=256)


@pytest.fixture(scope="module")
def small() -> HairNet:
    torch.manual_seed(0)
    return HairNet(SMALL).eval()


@pytest.mark.parametrize(
    "grown",
    [
        {"width": 0.25, "feature_channels": 32},  # every hidden count doubled
        {"width": 0.2, "feature_channels": 20, "mlp_hidden": 384},  # some copied, some not
    ],
)
def test_the_wider_network_gives_the_same_strands(small, grown):
    wide = widen(small, ModelConfig(**{**SMALL.__dict__, **grown}), noise=0.05).eval()
    assert wide.num_params() > small.num_params()
    image = torch.rand(3, *IMAGE_SHAPE)
    with torch.no_grad():
        for got, want in zip(wide(image), small(image), strict=True):
            torch.testing.assert_close(got, want, rtol=0, atol=1e-5)


def test_copies_are_read_unequally_but_sum_to_the_original(small):
    """The consumer of a doubled layer reads its two copies with different weights (so
    they can learn apart) whose sum is the narrow weight (so the function is kept)."""
    wide = widen(small, ModelConfig(**{**SMALL.__dict__, "width": 0.25}), noise=0.05)
    old = small.decoder.conv2.weight.detach()  # consumes conv1's channels
    new = wide.decoder.conv2.weight.detach()
    n = old.shape[1]
    assert new.shape[1] == 2 * n
    first, second = new[: old.shape[0], :n], new[: old.shape[0], n:]
    torch.testing.assert_close(first + second, old, rtol=0, atol=1e-6)
    assert not torch.allclose(first, second)


def test_only_hidden_channels_may_grow(small):
    assert can_widen(SMALL, ModelConfig(**{**SMALL.__dict__, "width": 0.5}))
    for other in ({"width": 0.0625, "feature_channels": 8}, {"z_dim": 64}, {"image_size": 128}):
        wide = ModelConfig(**{**SMALL.__dict__, **other})
        assert not can_widen(SMALL, wide)
        with pytest.raises(ValueError, match="not .* widened"):
            widen(small, wide)
