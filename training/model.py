"""The HairNet network (Zhou et al., ECCV 2018, appendix B), in one file.

    image (B, 3, 256, 256) ─encoder─▶ z (B, 512) ─decoder─▶ features (B, C, 32, 32)
    features (B, C, H, W) ─strand decoder─▶ positions (B, 300, H, W), curvatures (B, 100, H, W)

The three parts are separate modules because they are exported as three ONNX graphs
(docs/ARCHITECTURE.md): the service upsamples the features bilinearly to H×W before the
strand decoder to choose the strand density (paper §3.4), so only the strand decoder sees
a dynamic H, W.

Paper configuration (`ModelConfig()`): 17.86 M parameters (71.4 MB fp32) and 11.8 GFLOP
per image at 32×32 strands (1 multiply-add = 2 FLOP), which is what SPEC §6 quotes. Those
figures pin the decoder down: its "deconvolutions" are ×2 bilinear upsampling followed by
a 3×3 convolution at the higher resolution. A stride-2 transposed 3×3 convolution has the
same parameters but costs only a quarter of the multiply-adds (7.1 GFLOP in all), so it is
not what the paper counted; upsample + conv also avoids checkerboard artefacts.

Positions are offsets from each strand's root in metres (SPEC §3), point-major: channel
3·i + k is axis k of point i. `to_strands` turns them into (B, H, W, 100, 3).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
import torch.nn as nn
import torch.nn.functional as F

# the encoder's input side, the decoder's output grid, points per strand: the model-folder
# contract's (hairnet/model_folder.py), which the exported graphs must keep
from hairnet.model_folder import GRID, INPUT_SIZE, POINTS


@dataclass
class ModelConfig:
    image_size: int = 256  # resolution the conv stack runs at; < 256 avg-pools the input first
    width: float = 1.0  # multiplier on every hidden channel count (0.5 = half width)
    z_dim: int = 512  # latent hairstyle code (the ONNX contract says 512; keep it)
    feature_channels: int = 512  # C of the strand features (N, C, 32, 32) the decoder emits
    mlp_hidden: int = 512  # hidden channels of each strand-decoder 1×1 MLP, before `width`

    def __post_init__(self) -> None:
        if INPUT_SIZE % self.image_size or self.image_size < 32:
            raise ValueError(
                f"image_size must divide {INPUT_SIZE} and be ≥ 32, got {self.image_size}"
            )
        if self.width <= 0:
            raise ValueError(f"width must be positive, got {self.width}")

    def ch(self, n: int) -> int:
        """A hidden channel count scaled by `width` (at least 8)."""
        return max(8, int(round(n * self.width)))


# ------------------------------------------------------------------------------ encoder
class Encoder(nn.Module):
    """Orientation image → hairstyle code z, by conv stack, global max-pool and tanh.

    At image_size 256 the stack ends at 8×8 (paper: 512×8×8 → max-pool 8×8); at 128 it ends
    at 4×4. The max-pool is global either way.
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.downsample = INPUT_SIZE // cfg.image_size
        c = cfg.ch
        # (in, out, kernel, stride, padding); sizes for a 256 input
        spec = [
            (3, c(32), 8, 2, 3),  # (B, 32, 128, 128)
            (c(32), c(64), 8, 2, 3),  # (B, 64, 64, 64)
            (c(64), c(128), 6, 2, 2),  # (B, 128, 32, 32)
            (c(128), c(256), 4, 2, 1),  # (B, 256, 16, 16)
            (c(256), c(256), 3, 1, 1),  # (B, 256, 16, 16)
            (c(256), c(512), 4, 2, 1),  # (B, 512, 8, 8)
            (c(512), cfg.z_dim, 3, 1, 1),  # (B, z, 8, 8)
        ]
        self.convs = nn.ModuleList(nn.Conv2d(i, o, k, s, p) for i, o, k, s, p in spec)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        x = image  # (B, 3, 256, 256) float in [0, 1]
        if self.downsample > 1:
            x = F.avg_pool2d(x, self.downsample)  # (B, 3, image_size, image_size)
        for conv in self.convs:
            x = F.relu(conv(x))
        x = torch.amax(x, dim=(2, 3))  # (B, z): max-pool over the final 8×8 (or 4×4)
        return torch.tanh(x)  # (B, z)


# ------------------------------------------------------------------------------ decoder
class Decoder(nn.Module):
    """z → strand features on the 32×32 scalp grid: two fc layers to a 4×4 map, then three
    times (×2 bilinear upsampling, 3×3 conv)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        c = cfg.ch
        self.c0 = c(256)
        self.fc1 = nn.Linear(cfg.z_dim, c(1024))
        self.fc2 = nn.Linear(c(1024), self.c0 * 4 * 4)
        self.conv1 = nn.Conv2d(self.c0, c(512), 3, 1, 1)  # at 8×8
        self.conv2 = nn.Conv2d(c(512), c(512), 3, 1, 1)  # at 16×16
        self.conv3 = nn.Conv2d(c(512), cfg.feature_channels, 3, 1, 1)  # at 32×32

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        x = F.relu(self.fc1(z))  # (B, 1024)
        x = F.relu(self.fc2(x)).view(-1, self.c0, 4, 4)  # (B, 256, 4, 4)
        for conv in (self.conv1, self.conv2, self.conv3):
            x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
            x = F.relu(conv(x))
        return x  # (B, C, 32, 32)


# ------------------------------------------------------------------------------ strand decoder
def mlp_1x1(c_in: int, hidden: int, c_out: int) -> nn.Sequential:
    """Per-cell MLP as 1×1 convolutions, so it runs on a feature map of any H, W."""
    return nn.Sequential(
        nn.Conv2d(c_in, hidden, 1),
        nn.ReLU(),
        nn.Conv2d(hidden, hidden, 1),
        nn.ReLU(),
        nn.Conv2d(hidden, c_out, 1),
    )


class StrandDecoder(nn.Module):
    """Strand features → 100 root-relative points (metres) and 100 curvatures per cell."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        h = cfg.ch(cfg.mlp_hidden)
        self.position = mlp_1x1(cfg.feature_channels, h, 3 * POINTS)
        self.curvature = mlp_1x1(cfg.feature_channels, h, POINTS)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # features (B, C, H, W) → (B, 300, H, W) offsets, (B, 100, H, W) curvatures
        return self.position(features), self.curvature(features)


# ------------------------------------------------------------------------------ whole network
class HairNet(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.config = cfg
        self.encoder = Encoder(cfg)
        self.decoder = Decoder(cfg)
        self.strand_decoder = StrandDecoder(cfg)

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.encoder(image)  # (B, z)
        features = self.decoder(z)  # (B, C, 32, 32)
        return self.strand_decoder(features)  # (B, 300, 32, 32), (B, 100, 32, 32)

    def num_params(self) -> int:
        return sum(p.numel() for p in self.parameters())

    @classmethod
    def from_checkpoint(cls, path: str | Path, map_location: str = "cpu") -> HairNet:
        """Rebuild the network from the model arguments stored in a training checkpoint."""
        # our own checkpoints: they also hold optimizer and numpy RNG state
        ckpt = torch.load(path, map_location=map_location, weights_only=False)
        model = cls(ModelConfig(**ckpt["model_args"]))
        model.load_state_dict(ckpt["model"])
        return model.eval()


def to_strands(positions: torch.Tensor) -> torch.Tensor:
    """Point-major position channels → strand arrays.

    positions : (B, 300, H, W)
    returns : (B, H, W, 100, 3), same unit
    """
    b, _, h, w = positions.shape
    return positions.view(b, POINTS, 3, h, w).permute(0, 3, 4, 1, 2)


def from_strands(strands: torch.Tensor) -> torch.Tensor:
    """Inverse of `to_strands`: (B, H, W, 100, 3) → (B, 300, H, W)."""
    b, h, w = strands.shape[:3]
    return strands.permute(0, 3, 4, 1, 2).reshape(b, 3 * POINTS, h, w)


def count_flops(model: HairNet, grid: int = GRID) -> dict[str, float]:
    """Forward FLOPs per image (2 per multiply-add) of conv and linear layers, by hooks.

    grid : strand-decoder resolution; 32 = the decoder's own 1K strands
    returns : {"encoder", "decoder", "strand_decoder", "total"} in FLOP
    """
    counts = {"encoder": 0.0, "decoder": 0.0, "strand_decoder": 0.0}

    def hook(part: str):
        def fn(mod: nn.Module, inp: tuple, out: torch.Tensor) -> None:
            if isinstance(mod, nn.Conv2d):
                k = mod.in_channels // mod.groups * mod.kernel_size[0] * mod.kernel_size[1]
                counts[part] += 2.0 * k * out[0].numel()
            elif isinstance(mod, nn.Linear):
                counts[part] += 2.0 * mod.in_features * mod.out_features

        return fn

    handles = [
        m.register_forward_hook(hook(part))
        for part in counts
        for m in getattr(model, part).modules()
        if isinstance(m, nn.Conv2d | nn.Linear)
    ]
    c = model.config.feature_channels
    with torch.no_grad():
        model.decoder(model.encoder(torch.zeros(1, 3, INPUT_SIZE, INPUT_SIZE)))
        model.strand_decoder(torch.zeros(1, c, grid, grid))
    for h in handles:
        h.remove()
    counts["total"] = sum(counts.values())
    return counts


def describe(cfg: ModelConfig) -> str:
    """One line with the size and cost of a configuration."""
    model = HairNet(cfg)
    n = model.num_params()
    f = count_flops(model)
    return (
        f"HairNet {asdict(cfg)}: {n / 1e6:.2f} M params ({4 * n / 1e6:.1f} MB fp32), "
        f"{f['total'] / 1e9:.2f} GFLOP/image at 32×32 strands "
        f"(encoder {f['encoder'] / 1e9:.2f}, decoder {f['decoder'] / 1e9:.2f}, "
        f"strand decoder {f['strand_decoder'] / 1e9:.2f})"
    )


if __name__ == "__main__":
    # python -m training.model: print the paper and CPU configurations
    print(describe(ModelConfig()))
    print(describe(ModelConfig(width=0.5, image_size=128, feature_channels=256)))
