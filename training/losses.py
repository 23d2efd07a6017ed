"""HairNet's training loss (paper eq. 1–5, SPEC §4 and §6).

    L = L_pos + λ1 · L_curv + λ2 · L_collision,   λ1 = 1.0, λ2 = 1e-4

All terms are means over the valid (hair-bearing) scalp cells and the 100 points of each
strand, then over the batch:

- eq. 1, L_pos: visibility-weighted squared distance of predicted and true points.
  Offsets and absolute positions differ by the same root, so the error is the same.
- eq. 2, L_curv: visibility-weighted squared curvature error.
- eq. 3–5, L_collision: for every point p_j of a strand (absolute position = root +
  offset) and every body ellipsoid k with centre (x_k, y_k, z_k) and semi-axes
  (a_k, b_k, c_k), the penetration depth 1 − ((x−x_k)/a_k)² − ((y−y_k)/b_k)² −
  ((z−z_k)/c_k)², clipped at 0, times the length of the segment p_{j−1} p_j that ends at
  the point (so a coarse and a fine strand through the same region cost the same).
  The segment length is treated as a constant weight (detached): otherwise the cheapest
  way to lower the term would be to shrink segments inside the body instead of moving
  them out.

Visibility weights are 10.0 for visible and 0.1 for invisible points (paper eq. 2); with
`use_visibility=False` every point weighs 1.0 (the paper's ablation).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn

from hairnet.bust import Bust
from hairnet.scalp import grid_scalp


def visibility_weights(
    visibility: torch.Tensor, visible: float = 10.0, invisible: float = 0.1
) -> torch.Tensor:
    """visibility : (B, 100, H, W) bool → (B, 100, H, W) float32 weights."""
    return torch.where(visibility, visible, invisible).float()


def masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean over the valid cells and the points of each sample, then over the batch.

    values : (B, 100, H, W) per-point values
    mask : (H, W) bool, valid scalp cells
    returns : () scalar
    """
    m = mask.to(values.dtype)
    n = m.sum().clamp(min=1.0) * values.shape[0] * values.shape[1]
    return (values * m).sum() / n


def position_loss(
    pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """Eq. 1. pred, target : (B, 100, 3, H, W) metres; weights : (B, 100, H, W)."""
    return masked_mean(weights * (pred - target).square().sum(2), mask)


def curvature_loss(
    pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """Eq. 2. pred, target : (B, 100, H, W) metres; weights : (B, 100, H, W)."""
    return masked_mean(weights * (pred - target).square(), mask)


def penetration_reference(points: torch.Tensor, ellipsoids: torch.Tensor) -> torch.Tensor:
    """Eq. 4–5 written out: the summed clipped penetration depth of every point into
    every ellipsoid. (`penetration` computes the same, faster; tests compare the two.)

    points : (B, 100, 3, H, W) absolute positions, metres (axis on dim 2)
    ellipsoids : (K, 6) x, y, z, a, b, c
    returns : (B, 100, H, W) ≥ 0, zero exactly for points outside every ellipsoid
    """
    depth = torch.zeros_like(points[:, :, 0])
    for e in ellipsoids:
        q2 = sum(((points[:, :, a] - e[a]) / e[3 + a]).square() for a in range(3))
        depth = depth + (1.0 - q2).clamp(min=0.0)
    return depth


class _Penetration(torch.autograd.Function):
    """1 − |(p − c_k) / r_k|² is linear in (p², p): all K ellipsoids are one (K, 6) × (6, n)
    matrix product, and the gradient is one more, 2 Σ_k [inside_k] s_k (c_k − p) with
    s_k = 1 / r_k². Points are shifted to the bust's middle first so that the expanded
    squares stay small in fp32 (error < 1e-6 against `penetration_reference`).
    Written out, the term is ~44 elementwise passes forward and more backward; forward +
    backward for a batch of 32 runs several times faster this way (docs/BENCHMARKS.md,
    "Figures moved out of the code")."""

    @staticmethod
    def forward(ctx, points: torch.Tensor, ellipsoids: torch.Tensor) -> torch.Tensor:
        origin = ellipsoids[:, :3].mean(0)  # (3,)
        c = ellipsoids[:, :3] - origin  # (K, 3) centres, shifted
        s = ellipsoids[:, 3:].reciprocal().square()  # (K, 3) 1 / r²
        weight = torch.cat([-s, 2.0 * c * s], dim=1)  # (K, 6)
        bias = 1.0 - (c.square() * s).sum(1)  # (K,)
        p = (points - origin.view(1, 1, 3, 1, 1)).permute(2, 0, 1, 3, 4)  # (3, B, 100, H, W)
        p = p.reshape(3, -1)  # (3, n) copy, n = B·100·H·W
        inside = torch.addmm(bias[:, None], weight, torch.cat([p.square(), p]))  # (K, n)
        active = inside > 0
        ctx.save_for_backward(p, active, c, s)
        ctx.shape = b, n, _, h, w = points.shape
        return inside.clamp_(min=0.0).sum(0).view(b, n, h, w)  # (B, 100, H, W)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        p, active, c, s = ctx.saved_tensors
        a = active.to(p.dtype)  # (K, n)
        g = grad.reshape(1, -1)  # (1, n), (B, 100, H, W) flattened like p
        gp = 2.0 * g * ((c * s).t() @ a - p * (s.t() @ a))  # (3, n)
        b, n, _, h, w = ctx.shape
        return gp.view(3, b, n, h, w).permute(1, 2, 0, 3, 4), None  # (B, 100, 3, H, W)


def penetration(points: torch.Tensor, ellipsoids: torch.Tensor) -> torch.Tensor:
    """Same as `penetration_reference`: (B, 100, 3, H, W), (K, 6) → (B, 100, H, W)."""
    return _Penetration.apply(points, ellipsoids)


def collision_loss(
    points: torch.Tensor, ellipsoids: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """Eq. 3. points : (B, 100, 3, H, W) absolute positions, metres; mask : (H, W)."""
    with torch.no_grad():  # segment lengths are weights, not something to optimise
        seg = (points[:, 1:] - points[:, :-1]).square().sum(2).sqrt()  # (B, 99, H, W)
        seg = torch.cat([torch.zeros_like(seg[:, :1]), seg], dim=1)  # the root has none
    return masked_mean(seg * penetration(points, ellipsoids), mask)


class HairLoss(nn.Module):
    """The full loss against the project's bust and 32×32 scalp (both fixed buffers).

    Everything runs in the network's channel-first layout, (B, 100, 3, H, W) for points:
    on permuted (B, H, W, 100, 3) views the strided reductions made the loss several times
    slower, by more than the smoke model's whole step.
    """

    def __init__(
        self,
        use_visibility: bool = True,
        visible_weight: float = 10.0,
        invisible_weight: float = 0.1,
        lambda_curv: float = 1.0,
        lambda_collision: float = 1e-4,
        bust: Bust | None = None,
    ):
        super().__init__()
        bust = bust or Bust()
        scalp = grid_scalp(bust=bust)
        self.use_visibility = use_visibility
        self.visible_weight, self.invisible_weight = visible_weight, invisible_weight
        self.lambda_curv, self.lambda_collision = lambda_curv, lambda_collision
        roots = torch.from_numpy(scalp.roots.astype(np.float32)).permute(2, 0, 1)  # (3, 32, 32)
        self.register_buffer("roots", roots.contiguous())
        self.register_buffer("mask", torch.from_numpy(scalp.mask))  # (32, 32) bool
        self.register_buffer("ellipsoids", torch.from_numpy(bust.ellipsoids.astype(np.float32)))

    def forward(
        self,
        positions: torch.Tensor,
        curvatures: torch.Tensor,
        offsets: torch.Tensor,
        target_curvatures: torch.Tensor,
        visibility: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        """
        positions : (B, 300, 32, 32) predicted offsets, metres (network output)
        curvatures : (B, 100, 32, 32) predicted curvatures, metres
        offsets : (B, 100, 3, 32, 32) true offsets; target_curvatures : (B, 100, 32, 32)
        visibility : (B, 100, 32, 32) bool
        returns : {"loss", "pos", "curv", "collision"} scalars (fp32)
        """
        b, _, h, w = positions.shape
        pred = positions.float().reshape(b, 100, 3, h, w)  # (B, 100, 3, 32, 32)
        curv = curvatures.float()  # (B, 100, 32, 32)
        if self.use_visibility:
            wgt = visibility_weights(visibility, self.visible_weight, self.invisible_weight)
        else:
            wgt = torch.ones(visibility.shape, device=pred.device)
        l_pos = position_loss(pred, offsets, wgt, self.mask)
        l_curv = curvature_loss(curv, target_curvatures, wgt, self.mask)
        absolute = pred + self.roots  # (B, 100, 3, 32, 32), metres
        l_col = collision_loss(absolute, self.ellipsoids, self.mask)
        loss = l_pos + self.lambda_curv * l_curv + self.lambda_collision * l_col
        return {"loss": loss, "pos": l_pos, "curv": l_curv, "collision": l_col}
