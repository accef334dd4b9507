"""Named camera rigs: the synthetic rig's EgoBody3M-like 4-camera Double Sphere headset and a different "headset B".

These are geometry only (cameras, intrinsics, ``headset_from_camera``), so every layer can name a preset's default rig
(``epfv2_zoo.create_model(name).default_rig``); how each headset is *worn* on a synthetic body lives with the bodies
(:mod:`epfv2_zoo.data.synthetic.rigs`).

Frames: ``headset_from_camera`` maps OpenCV camera axes (x right, y down, z forward) to the headset frame
(x left, y up, z forward), metres. A camera is placed by its position, the yaw of its optical axis
(degrees, positive = towards the headset's left), its pitch (degrees, positive = looking down) and a roll
about the optical axis; its image "up" is the headset's up made orthogonal to the optical axis.

``default_rig`` imitates EgoBody3M's headset (view order cam0..cam3): cam0 / cam3 are side cameras on
the left / right looking sideways and down, cam1 / cam2 front cameras looking forward and down, all
wide-angle Double Sphere fisheyes. The angles were tuned so that the per-camera fraction of the 26 joints
inside the image on typical synthetic motion is close to the real sample's (cam0 0.75, cam1 0.28,
cam2 0.31, cam3 0.77; ``tests/test_synthetic_rig.py`` measures and prints it). ``headset_b_rig`` is a
3-camera Kannala-Brandt headset with other placements, for fine-tuning to a new device.

One name per rig: the ``Rig.name`` it carries (``"synthetic_egobody3m"``, ``"synthetic_headset_b"``), which
``rig.json`` files and weight records store. The short names ``"default"`` and ``"headset-b"`` are aliases only
(:data:`RIG_ALIASES`), accepted where a rig is named in a command-line flag or a config (``rig: default``).

Rig facts live here too: :data:`EGOBODY3M_LIKE_RIG` (the presets' default rig) and :data:`VIEW_PREFERENCE` (which
cameras a model with fewer views keeps).
"""

from __future__ import annotations

import math

import torch

from epfv2_zoo.geometry.cameras import get_camera_model
from epfv2_zoo.geometry.rig import CameraSpec, Rig

#: The paper's input size (H, W) for EgoBody3M. A rig has no default size: every builder takes the model's input size
#: (``EPFv2Config.image_size``, e.g. ``create_model(name).cfg.image_size``).
PAPER_IMAGE_SIZE = (256, 320)


def camera_pose(position: tuple[float, float, float], yaw_deg: float, pitch_deg: float,
                roll_deg: float = 0.0) -> list[list[float]]:
    """``headset_from_camera`` (4x4 nested list) of a camera at ``position`` (headset frame, m).

    The optical axis (camera +z) is ``(sin(yaw) cos(pitch), -sin(pitch), cos(yaw) cos(pitch))`` in the
    headset frame; camera +y (image down) is the headset's down made orthogonal to it, then both are
    rolled by ``roll_deg`` about the optical axis.
    """
    yaw, pitch, roll = (math.radians(a) for a in (yaw_deg, pitch_deg, roll_deg))
    z = torch.tensor([math.sin(yaw) * math.cos(pitch), -math.sin(pitch), math.cos(yaw) * math.cos(pitch)],
                     dtype=torch.float64)
    down = torch.tensor([0.0, -1.0, 0.0], dtype=torch.float64)
    y = down - (down @ z) * z
    if y.norm() < 1e-6:  # looking straight down: image down = headset backward
        y = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64)
    y = y / y.norm()
    x = torch.cross(y, z, dim=0)
    c, s = math.cos(roll), math.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    pose = torch.eye(4, dtype=torch.float64)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, y, z
    pose[:3, 3] = torch.tensor(position, dtype=torch.float64)
    return pose.tolist()


def _focal_for_fov(model: str, distortion: tuple[float, ...], half_fov_deg: float, half_extent_px: float) -> float:
    """Focal length (px) that puts a ray ``half_fov_deg`` off-axis at ``half_extent_px`` from the centre."""
    cls = get_camera_model(model)
    a = math.radians(half_fov_deg)
    point = torch.tensor([[math.sin(a), 0.0, math.cos(a)]], dtype=torch.float64)
    params = torch.tensor([1.0, 1.0, 0.0, 0.0, *distortion], dtype=torch.float64)
    uv, valid = cls.project(params, point)
    if not bool(valid.all()) or float(uv[0, 0]) <= 0:
        raise ValueError(f"{model} with {distortion} cannot see {half_fov_deg} degrees off-axis")
    return half_extent_px / float(uv[0, 0])


def _camera(name: str, model: str, distortion: tuple[float, ...], hfov_deg: float, image_size: tuple[int, int],
            pose: list[list[float]]) -> CameraSpec:
    """A camera with horizontal field of view ``hfov_deg``, square pixels and a centred principal point."""
    h, w = image_size
    f = _focal_for_fov(model, distortion, hfov_deg / 2.0, w / 2.0)
    params = (f, f, (w - 1) / 2.0, (h - 1) / 2.0, *distortion)
    return CameraSpec(name=name, model=model, params=params, width=w, height=h, headset_from_camera=pose)


def _check_size(image_size: tuple[int, int]) -> tuple[int, int]:
    if len(image_size) != 2 or any(int(s) != s or s < 8 for s in image_size):
        raise ValueError(f"image_size must be (H, W) with integers >= 8, got {image_size}")
    return int(image_size[0]), int(image_size[1])


#: Double Sphere (xi, alpha) of the synthetic fisheyes (a typical wide lens, ~190 degrees).
_DS = (-0.18, 0.59)
_SIDE = {"position": (0.075, -0.01, 0.015), "yaw": 80.0, "pitch": 52.0, "roll": 0.0, "hfov": 150.0}
_FRONT = {"position": (0.05, -0.01, 0.09), "yaw": 25.0, "pitch": 7.0, "roll": 0.0, "hfov": 175.0}


def default_rig(image_size: tuple[int, int], channels: int = 1) -> Rig:
    """The EgoBody3M-like rig: 4 monochrome Double Sphere cameras (cam0 left side, cam1 front left,
    cam2 front right, cam3 right side), all ``image_size = (H, W)`` px (the paper uses ``(256, 320)``)."""
    size = _check_size(image_size)

    def mirror(spec: dict, sign: float) -> list[list[float]]:
        x, y, z = spec["position"]
        return camera_pose((sign * x, y, z), sign * spec["yaw"], spec["pitch"], sign * spec["roll"])

    cams = (
        _camera("cam0", "double_sphere", _DS, _SIDE["hfov"], size, mirror(_SIDE, 1.0)),
        _camera("cam1", "double_sphere", _DS, _FRONT["hfov"], size, mirror(_FRONT, 1.0)),
        _camera("cam2", "double_sphere", _DS, _FRONT["hfov"], size, mirror(_FRONT, -1.0)),
        _camera("cam3", "double_sphere", _DS, _SIDE["hfov"], size, mirror(_SIDE, -1.0)),
    )
    return Rig(name="synthetic_egobody3m", cameras=cams, channels=channels)


#: Kannala-Brandt coefficients (k1..k4) of headset B's lenses (mild, monotonic to > 100 degrees).
_KB = (0.02, -0.004, 0.0005, 0.0)


def headset_b_rig(image_size: tuple[int, int], channels: int = 1) -> Rig:
    """"Headset B": 3 Kannala-Brandt (OpenCV fisheye) cameras, placed unlike :func:`default_rig`:
    two lower front-corner cameras looking down and outward, and one centre camera looking steeply down."""
    size = _check_size(image_size)
    cams = (
        _camera("left", "kannala_brandt", _KB, 150.0, size, camera_pose((0.06, -0.03, 0.06), 35.0, 55.0, 10.0)),
        _camera("centre", "kannala_brandt", _KB, 140.0, size, camera_pose((0.0, -0.045, 0.07), 0.0, 70.0)),
        _camera("right", "kannala_brandt", _KB, 150.0, size, camera_pose((-0.06, -0.03, 0.06), -35.0, 55.0, -10.0)),
    )
    return Rig(name="synthetic_headset_b", cameras=cams, channels=channels)


EGOBODY3M_LIKE_RIG = "synthetic_egobody3m"
HEADSET_B_RIG = "synthetic_headset_b"
_BUILDERS = {EGOBODY3M_LIKE_RIG: default_rig, HEADSET_B_RIG: headset_b_rig}
#: Short alias -> the rig's one name (for flags and configs; module docstring).
RIG_ALIASES = {"default": EGOBODY3M_LIKE_RIG, "headset-b": HEADSET_B_RIG}
#: The rigs' names (``Rig.name``).
RIG_NAMES = tuple(_BUILDERS)
#: Which cameras a model with fewer views than the rig keeps, best first (the side cameras see most of the body).
VIEW_PREFERENCE: dict[str, tuple[str, ...]] = {
    EGOBODY3M_LIKE_RIG: ("cam0", "cam3", "cam1", "cam2"),
    HEADSET_B_RIG: ("left", "right", "centre"),
}


def rig_name(name: str) -> str:
    """The one name of the rig ``name`` (its ``Rig.name``, or an alias of :data:`RIG_ALIASES`)."""
    name = RIG_ALIASES.get(name, name)
    if name not in _BUILDERS:
        raise ValueError(f"unknown synthetic rig {name!r}; known: {sorted(_BUILDERS)} (aliases: {sorted(RIG_ALIASES)})")
    return name


def get_rig(name: str, image_size: tuple[int, int], channels: int = 1) -> Rig:
    """A named rig (``"synthetic_egobody3m"``, ``"synthetic_headset_b"`` or an alias) at ``image_size = (H, W)`` px."""
    return _BUILDERS[rig_name(name)](image_size, channels)
