"""A trained network grown wider without changing what it computes (Net2WiderNet).

Chen, Goodfellow and Shlens, "Net2Net: Accelerating Learning via Knowledge Transfer"
(ICLR 2016): a hidden layer of n units becomes one of m ≥ n by copying units, unit j of
the wider layer a copy of unit j mod n of the narrow one; each consumer of that layer
divides the weight it gives a copied unit by the number of copies, so the sum it forms is
the same. ReLU and the decoder's bilinear upsampling act on each channel alone, and the
encoder's global max-pool sees the same z, so the wider network's outputs are the narrow
one's. Copies that stay identical learn identically; the consumers' shares of each copy
are therefore made unequal by a small zero-sum perturbation (`noise`, relative to the
layer's weight scale), which keeps the sum, and so the function, exact.

This is how a chunk moves from the half-width network to a wider one without starting
again from random weights (`training.train --init FOLDER` with a wider configuration:
`width`, `feature_channels`, `mlp_hidden` may grow; `image_size` and `z_dim` may not).
"""

from __future__ import annotations

from dataclasses import asdict

import torch
from torch import nn

from .model import HairNet, ModelConfig

GROWS = ("width", "feature_channels", "mlp_hidden")  # what a widening may change


def can_widen(small: ModelConfig, wide: ModelConfig) -> bool:
    """Whether `wide` is `small` with some hidden channel counts grown (none shrunk): every
    count is `ModelConfig.ch` of a `GROWS` field, and `ch` never falls as they rise."""
    a, b = asdict(small), asdict(wide)
    return all(b[k] >= a[k] if k in GROWS else b[k] == a[k] for k in a)


def _copies(n_old: int, n_new: int) -> torch.Tensor:
    """(n_new,) the narrow unit each wide unit copies: j mod n_old (balanced copies)."""
    return torch.arange(n_new) % n_old


class _Widener:
    def __init__(self, noise: float, seed: int) -> None:
        self.noise = noise
        self.gen = torch.Generator().manual_seed(seed)

    def layer(
        self,
        old: nn.Conv2d | nn.Linear,
        new: nn.Conv2d | nn.Linear,
        rows: torch.Tensor,
        cols: torch.Tensor,
    ) -> None:
        """new's weight (out, in, …) from old's: output unit i copies old row rows[i];
        input column j reads old column cols[j], shared among that column's copies."""
        w = old.weight.detach()[rows][:, cols]  # (out_new, in_new, …)
        count = torch.bincount(cols, minlength=old.weight.shape[1]).to(w.dtype)[cols]
        shape = (1, -1) + (1,) * (w.dim() - 2)
        w = w / count.view(shape)
        if self.noise > 0 and (count > 1).any():
            eps = torch.randn(w.shape, generator=self.gen, dtype=w.dtype)
            # zero-sum over each narrow column's copies: the consumer's sum is unchanged
            n_old = old.weight.shape[1]
            mean = torch.zeros((w.shape[0], n_old) + w.shape[2:], dtype=w.dtype)
            mean.index_add_(1, cols, eps)
            eps = eps - mean[:, cols] / count.view(shape)
            w = w + self.noise * old.weight.detach().std() * eps * (count.view(shape) > 1)
        with torch.no_grad():
            new.weight.copy_(w)
            new.bias.copy_(old.bias.detach()[rows])


def widen(small: HairNet, wide_config: ModelConfig, noise: float = 1e-3, seed: int = 0) -> HairNet:
    """`small` grown to `wide_config` (see the module); its outputs equal small's up to
    float rounding. Raises ValueError when `wide_config` is not a widening of small's."""
    if not can_widen(small.config, wide_config):
        raise ValueError(
            f"{asdict(wide_config)} is not {asdict(small.config)} widened "
            f"(only {', '.join(GROWS)} may grow)"
        )
    wide = HairNet(wide_config)
    op = _Widener(noise, seed)

    def chain(pairs: list[tuple[nn.Module, nn.Module]], cols: torch.Tensor) -> torch.Tensor:
        """Widen a chain of layers, each consuming the one before; returns the last
        layer's output copies."""
        for old, new in pairs:
            rows = _copies(old.weight.shape[0], new.weight.shape[0])
            op.layer(old, new, rows, cols)
            cols = rows
        return cols

    # encoder: image (3 channels) → … → z (fixed size, so the last rows copy nothing)
    enc = list(zip(small.encoder.convs, wide.encoder.convs, strict=True))
    chain(enc, torch.arange(3))

    # decoder: z → fc1 → fc2 (c0 channels × 4 × 4, channel-major) → conv1 → conv2 → conv3
    d_old, d_new = small.decoder, wide.decoder
    fc1_rows = chain([(d_old.fc1, d_new.fc1)], torch.arange(small.config.z_dim))
    c0 = _copies(d_old.c0, d_new.c0)  # (c0_new,)
    fc2_rows = (c0[:, None] * 16 + torch.arange(16)[None, :]).reshape(-1)
    op.layer(d_old.fc2, d_new.fc2, fc2_rows, fc1_rows)
    convs = [(getattr(d_old, n), getattr(d_new, n)) for n in ("conv1", "conv2", "conv3")]
    features = chain(convs, c0)

    # strand decoder: both MLPs read the features; their outputs (points) are fixed
    s_old, s_new = small.strand_decoder, wide.strand_decoder
    for mlp_old, mlp_new in ((s_old.position, s_new.position), (s_old.curvature, s_new.curvature)):
        chain([(mlp_old[i], mlp_new[i]) for i in (0, 2, 4)], features)
    return wide
