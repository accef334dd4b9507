"""Example inputs for export, checks and latency runs: a default rig, random and synthetic-like sequences.

Frames: headset x left, y up, z forward; world y-up; metres. Images are in [0, 1], ``(B, T, V, C, H, W)``.

* :func:`default_export_rig` — pinhole cameras tilted 45 degrees down, spread left to right (the layout of the
  paper's downward-facing headset cameras; a real rig file can be passed to the exporter instead);
* :func:`random_clip` — independent uniform images and random rigid headset poses (standing height);
* :func:`synthetic_clip` — what a tracker sees: smooth textures drifting over time and a smooth walking
  trajectory of the headset (yaw turning, slight bobbing), so consecutive frames are correlated as in real data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from epfv2_zoo.geometry.rig import CameraSpec, Rig, RigBatch
from epfv2_zoo.geometry.rotations import axis_angle_to_matrix
from epfv2_zoo.geometry.transforms import make_transform, yaw_rotation

Tensor = torch.Tensor


@dataclass
class ClipInputs:
    """One batch of model inputs: ``images (B, T, V, C, H, W)``, ``world_from_headset (B, T, 4, 4)``, the rig."""

    images: Tensor
    world_from_headset: Tensor
    rig: RigBatch

    def frame(self, t: int) -> tuple[Tensor, Tensor]:
        """Frame ``t``: images ``(B, V, C, H, W)`` and ``world_from_headset (B, 4, 4)``."""
        return self.images[:, t], self.world_from_headset[:, t]

    def to(self, device: torch.device | str) -> ClipInputs:
        """The same inputs on ``device`` (where the model is: they are made on the CPU)."""
        return ClipInputs(self.images.to(device), self.world_from_headset.to(device), self.rig.to(device=device))


def default_export_rig(views: int, height: int, width: int, channels: int = 1) -> Rig:
    """``views`` pinhole cameras of ``width x height`` px looking 45 degrees down, yaw-spread 0.6 rad apart."""
    cams = []
    for i in range(views):
        yaw = (i - (views - 1) / 2) * 0.6
        fwd = torch.tensor([math.sin(yaw), -1.0, math.cos(yaw)], dtype=torch.float64)
        fwd = fwd / fwd.norm()
        right = torch.linalg.cross(fwd, torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
        right = right / right.norm()  # camera x (image right)
        down = torch.linalg.cross(fwd, right)  # camera y (image down)
        pose = make_transform(torch.stack([right, down, fwd], dim=-1),
                              torch.tensor([0.05 * (i - (views - 1) / 2), 0.0, 0.05], dtype=torch.float64))
        f = width * 0.35
        cams.append(CameraSpec(name=f"cam{i}", model="pinhole", params=[f, f, (width - 1) / 2, (height - 1) / 2,
                                                                        0.0, 0.0, 0.0, 0.0, 0.0],
                               width=width, height=height, headset_from_camera=pose.tolist()))
    return Rig(name=f"export-{views}-view", cameras=tuple(cams), channels=channels)


def _poses(yaw: Tensor, pitch: Tensor, position: Tensor) -> Tensor:
    """``(B, T)`` yaw / pitch (rad) and ``(B, T, 3)`` positions (m) -> ``world_from_headset (B, T, 4, 4)``."""
    zero = torch.zeros_like(pitch)
    tilt = axis_angle_to_matrix(torch.stack([pitch, zero, zero], dim=-1))
    return make_transform(yaw_rotation(yaw) @ tilt, position)


def _jittered_rig(rig: Rig, batch: int, generator: torch.Generator) -> RigBatch:
    """``rig`` repeated ``batch`` times, each sample's cameras shifted by up to 5 mm (calibrations differ)."""
    rb = rig.to_batch(batch)
    shift = (torch.rand(batch, rig.num_views, 3, generator=generator) - 0.5) * 0.01
    pose = rb.headset_from_camera.clone()
    pose[..., :3, 3] += shift
    return RigBatch(rb.model_ids, rb.params, rb.image_size, pose, rb.model_names)


def random_clip(rig: Rig, batch: int, frames: int, height: int, width: int, seed: int = 0) -> ClipInputs:
    """Uniform random images and independent random headset poses (yaw anywhere, pitch +-0.3 rad, y ~ 1.6 m)."""
    g = torch.Generator().manual_seed(seed)
    images = torch.rand(batch, frames, rig.num_views, rig.channels, height, width, generator=g)
    yaw = (torch.rand(batch, frames, generator=g) * 2 - 1) * math.pi
    pitch = (torch.rand(batch, frames, generator=g) * 2 - 1) * 0.3
    position = torch.randn(batch, frames, 3, generator=g) * 0.5
    position[..., 1] = 1.6 + 0.1 * torch.randn(batch, frames, generator=g)
    return ClipInputs(images, _poses(yaw, pitch, position), _jittered_rig(rig, batch, g))


def synthetic_clip(rig: Rig, batch: int, frames: int, height: int, width: int, seed: int = 0,
                   fps: float = 30.0) -> ClipInputs:
    """Smoothly drifting sinusoidal textures and a smooth walking headset trajectory at ``fps`` frames/s."""
    g = torch.Generator().manual_seed(seed)
    b, v, c = batch, rig.num_views, rig.channels
    time = torch.arange(frames, dtype=torch.float32) / fps  # (T,) s
    ys = torch.linspace(0, 1, height)[:, None]
    xs = torch.linspace(0, 1, width)[None, :]
    freq = 2 + 6 * torch.rand(b, 1, v, c, 2, generator=g)  # cycles per image
    speed = torch.randn(b, 1, v, c, 2, generator=g)  # image widths per second
    t6 = time[None, :, None, None, None, None]  # (1, T, 1, 1, 1, 1)
    phase = (freq[..., 0, None, None] * (xs + speed[..., 0, None, None] * t6)
             + freq[..., 1, None, None] * (ys + speed[..., 1, None, None] * t6))
    images = 0.5 + 0.4 * torch.sin(2 * math.pi * phase)  # (B, T, V, C, H, W)
    heading = (torch.rand(b, 1, generator=g) * 2 - 1) * math.pi
    turn = torch.randn(b, 1, generator=g) * 0.5  # rad/s
    yaw = heading + turn * time
    pitch = -0.2 + 0.05 * torch.sin(2 * math.pi * 0.5 * time).expand(b, -1)
    step = 1.2 * torch.stack([torch.sin(yaw), torch.zeros_like(yaw), torch.cos(yaw)], dim=-1) / fps  # walk 1.2 m/s
    position = torch.cumsum(step, dim=1)
    position[..., 1] = 1.6 + 0.02 * torch.sin(2 * math.pi * 2.0 * time)
    return ClipInputs(images.contiguous(), _poses(yaw, pitch, position), _jittered_rig(rig, b, g))
