"""Ego4View-Syn reader (EgoRear, ICCV 2025): four RGB fisheye views, 16 device-relative joints, single frames.

On disk::

    <root>/{train,validation,test}.txt             character folder names, one per line
    <root>/<character>/<sequence>/fisheye_rgb/camera_{front,back}_{left,right}/<frame>.jpg   RGB 872x872
    <root>/<character>/<sequence>/json_smplx_gendered/<frame>.json

Calibration: one OCamCalib JSON per camera, ``<calibration_dir>/camera_<name>.json`` (the files EgoRear ships
in ``pose_estimation/utils/camera_calib_file/ego4view/``), read with
:func:`~epfv2_zoo.geometry.cameras.ocam.ocam_params_from_json`. ``use_affine=False`` by default, as EgoRear's
projection ignores the affine; a calibration file may add ``headset_from_camera`` (4x4, m) to override the
default placement below.

Conventions:

* Joints: ``joints.<name>.device_pts3d`` is device-relative, **cm, OpenCV axes** (x right, y down, z forward).
  The zoo's headset frame (x left, y up, z forward, m) is ``headset = M device / 100`` with
  ``M = diag(-1, -1, 1)``.
* View order FL, FR, BL, BR (``camera_front_left``, ``camera_front_right``, ``camera_back_left``,
  ``camera_back_right``).
* Default rig placement, from EgoRear's ``get_camera_relative_pts3d`` (``ego4view_syn``): camera-frame
  points are ``p_cam = p_dev + o`` for the front cameras and ``p_cam = Rz(180) p_dev + o`` for the back
  ones, with ``o`` = FL (6, 0, 0), FR (-6, 0, 0), BL (-6, 37, 0), BR (6, 37, 0) cm **in the camera frame**
  (added after the rotation). Hence ``device_from_camera = [R^T | -R^T o]``: camera centres at device
  FL (-6, 0, 0), FR (6, 0, 0), BL (-6, 37, 0), BR (6, 37, 0) cm. (The reference's "front-left +6 cm x" is
  the offset ``o``, not the centre.)
* 2D labels are the rig's projections of the 3D labels (exactly EgoRear's projection, in pixels);
  ``visibility`` = the model's validity and inside the image. Each view is resized or padded to
  ``image_size`` with the camera updated (:mod:`epfv2_zoo.data.image_io`).
* No headset pose: ``world_from_headset`` and ``joints_world`` are ``None``; clips are single frames
  (``T = 1``). ``frame_indices`` is the integer frame file name (-1 if it is not a number).
* Bad input raises ``ValueError`` naming the file (``on_error="skip"``: logged, the next good frame is served).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import torch

from epfv2_zoo.body import EGO4VIEW_SKELETON
from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.data.folder import SkippingDataset
from epfv2_zoo.data.image_io import FitMode, fit_image, fit_rig, read_image
from epfv2_zoo.data.input_size import as_size, required_image_size
from epfv2_zoo.geometry.cameras.ocam import ocam_params_from_json
from epfv2_zoo.geometry.rig import CameraSpec, Rig, project_to_views
from epfv2_zoo.geometry.transforms import invert_transform, make_transform

Tensor = torch.Tensor

CAMERA_NAMES = ("camera_front_left", "camera_front_right", "camera_back_left", "camera_back_right")
#: EgoRear's camera-frame offsets ``o`` (cm): ``p_cam = R p_dev + o``.
CAMERA_OFFSETS_CM = {"camera_front_left": (6.0, 0.0, 0.0), "camera_front_right": (-6.0, 0.0, 0.0),
                     "camera_back_left": (-6.0, 37.0, 0.0), "camera_back_right": (6.0, 37.0, 0.0)}
#: Device (OpenCV axes) to headset (x left, y up, z forward).
HEADSET_FROM_DEVICE_AXES = torch.diag(torch.tensor([-1.0, -1.0, 1.0], dtype=torch.float64))
IMAGE_SIZE = (872, 872)


@dataclass
class Ego4ViewConfig:
    """Attributes:
        root: dataset root (holds the split ``.txt`` files and the character folders).
        calibration_dir: folder with ``camera_<name>.json`` OCamCalib files for the four cameras.
        split: which list file to read.
        characters: explicit character folders (overrides the split file).
        image_size: common input size ``(H, W)``: the model's. ``None`` (the default): the DataModule's, which
            ``epfv2 fit`` takes from the model (:mod:`epfv2_zoo.data.input_size`).
        resize_mode: ``"resize"`` or ``"pad"``.
        use_affine: apply the calibration's affine (EgoRear ignores it: default False).
        on_error: ``"raise"`` or ``"skip"`` (logged).
    """

    root: str
    calibration_dir: str
    split: Literal["train", "validation", "test"] = "train"
    characters: list[str] | None = None
    image_size: tuple[int, int] | None = None
    resize_mode: FitMode = "resize"
    use_affine: bool = False
    on_error: Literal["raise", "skip"] = "raise"

    def __post_init__(self) -> None:
        if self.split not in ("train", "validation", "test"):
            raise ValueError(f"split must be 'train', 'validation' or 'test', got {self.split!r}")
        if self.on_error not in ("raise", "skip"):
            raise ValueError(f"on_error must be 'raise' or 'skip', got {self.on_error!r}")
        self.image_size = as_size(self.image_size)


def default_headset_from_camera(name: str) -> Tensor:
    """``(4, 4)`` float64, metres: EgoRear's synthetic placement of camera ``name`` (module docstring)."""
    if name not in CAMERA_OFFSETS_CM:
        raise ValueError(f"unknown Ego4View camera {name!r}; known: {list(CAMERA_NAMES)}")
    rot = torch.eye(3, dtype=torch.float64)
    if name.startswith("camera_back"):
        rot = torch.diag(torch.tensor([-1.0, -1.0, 1.0], dtype=torch.float64))  # Rz(180)
    cam_from_device = make_transform(rot, torch.tensor(CAMERA_OFFSETS_CM[name], dtype=torch.float64) / 100.0)
    headset_from_device = make_transform(HEADSET_FROM_DEVICE_AXES, torch.zeros(3, dtype=torch.float64))
    return headset_from_device @ invert_transform(cam_from_device)


def load_ego4view_rig(calibration_dir: str | Path, use_affine: bool = False) -> Rig:
    """The four-camera ``ocam`` rig (native 872x872) from ``<calibration_dir>/camera_<name>.json``."""
    cams = []
    for name in CAMERA_NAMES:
        path = Path(calibration_dir) / f"{name}.json"
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise ValueError(f"missing calibration file {path}") from None
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not valid JSON: {e}") from None
        try:
            params = ocam_params_from_json(data, use_affine=use_affine)
            width, height = (int(v) for v in data.get("size", IMAGE_SIZE))
            pose = data.get("headset_from_camera", default_headset_from_camera(name).tolist())
            cams.append(CameraSpec(name, "ocam", params.tolist(), width, height, pose))
        except (ValueError, TypeError) as e:
            raise ValueError(f"{path}: {e}") from None
    return Rig("ego4view_syn", tuple(cams), channels=3)


@dataclass(frozen=True)
class FrameRef:
    character: str
    sequence: str
    frame: str


class Ego4ViewDataset(SkippingDataset):
    """Ego4View-Syn frames as single-sample :class:`EgoBatch` es (``B = 1``, ``T = 1``, ``V = 4``, ``C = 3``).

    Each sample: ``images (1, 1, 4, 3, H, W)`` in [0, 1]; ``joints_headset (1, 1, 16, 3)`` m;
    ``joints_2d (1, 1, 4, 16, 2)`` px; ``visibility (1, 1, 4, 16)``; ``joint_valid`` all True;
    ``frame_valid (1, 1)``; ``sequence_ids ["<character>/<sequence>"]``; ``frame_indices (1, 1)``.
    """

    def __init__(self, cfg: Ego4ViewConfig) -> None:
        size = required_image_size(cfg)  # the model's input size; before any file is read
        self._init_policy(cfg.on_error)
        self.cfg = cfg
        self.root = Path(cfg.root)
        self.native_rig = load_ego4view_rig(cfg.calibration_dir, cfg.use_affine)
        self.plans, self.rig = fit_rig(self.native_rig, size, cfg.resize_mode)
        self._rig_batch = self.rig.to_batch(1, dtype=torch.float64)
        self.frames = self._index()

    def characters(self) -> list[str]:
        if self.cfg.characters is not None:
            return list(self.cfg.characters)
        path = self.root / f"{self.cfg.split}.txt"
        if not path.is_file():
            raise ValueError(f"missing split file {path}")
        return [line.strip() for line in path.read_text().splitlines() if line.strip()]

    def _index(self) -> list[FrameRef]:
        frames: list[FrameRef] = []
        for character in self.characters():
            char_dir = self.root / character
            if not char_dir.is_dir():
                self._fail(f"missing character folder {char_dir}")
                continue
            for seq_dir in sorted(p for p in char_dir.iterdir() if p.is_dir()):
                json_dir = seq_dir / "json_smplx_gendered"
                if not json_dir.is_dir():
                    self._fail(f"missing folder {json_dir}")
                    continue
                for path in sorted(json_dir.glob("*.json")):
                    ref = FrameRef(character, seq_dir.name, path.stem)
                    missing = [p for p in self._image_paths(ref) if not p.is_file()]
                    if missing:
                        self._fail(f"missing image file {missing[0]}")
                        continue
                    frames.append(ref)
        return frames

    def _seq_dir(self, ref: FrameRef) -> Path:
        return self.root / ref.character / ref.sequence

    def _image_paths(self, ref: FrameRef) -> list[Path]:
        return [self._seq_dir(ref) / "fisheye_rgb" / name / f"{ref.frame}.jpg" for name in CAMERA_NAMES]

    def __len__(self) -> int:
        return len(self.frames)

    def _load(self, index: int) -> EgoBatch:
        return self.load_frame(self.frames[index])

    def load_frame(self, ref: FrameRef) -> EgoBatch:
        """Read one frame (raises ``ValueError`` naming the file on bad input)."""
        joints = read_device_joints(self._seq_dir(ref) / "json_smplx_gendered" / f"{ref.frame}.json")
        views = [fit_image(read_image(p, 3, (c.width, c.height)), plan)
                 for p, c, plan in zip(self._image_paths(ref), self.native_rig.cameras, self.plans)]
        joints_headset = (joints @ HEADSET_FROM_DEVICE_AXES.T / 100.0).view(1, 1, -1, 3)
        pix, visible = project_to_views(self._rig_batch, joints_headset)
        j = joints_headset.shape[2]
        frame_index = int(ref.frame) if ref.frame.isdigit() else -1
        return EgoBatch(
            images=torch.stack(views).view(1, 1, len(views), *views[0].shape),
            rig=self.rig.to_batch(1),
            joints_headset=joints_headset.float(),
            joints_2d=pix.float(),
            visibility=visible,
            joint_valid=torch.ones(1, 1, j, dtype=torch.bool),
            frame_valid=torch.ones(1, 1, dtype=torch.bool),
            sequence_ids=[f"{ref.character}/{ref.sequence}"],
            frame_indices=torch.tensor([[frame_index]], dtype=torch.long),
        )


def read_device_joints(path: Path) -> Tensor:
    """``(16, 3)`` float64 ``device_pts3d`` (cm, OpenCV axes) of the 16 joints in EGO4VIEW_SKELETON order."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"missing frame JSON {path}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not valid JSON: {e}") from None
    joints = data.get("joints") if isinstance(data, dict) else None
    if not isinstance(joints, dict):
        raise ValueError(f"{path}: missing key 'joints'")
    rows = []
    for name in EGO4VIEW_SKELETON.joint_names:
        entry = joints.get(name)
        if not isinstance(entry, dict) or "device_pts3d" not in entry:
            raise ValueError(f"{path}: missing key 'joints.{name}.device_pts3d'")
        try:
            value = torch.tensor(entry["device_pts3d"], dtype=torch.float64)
        except (TypeError, ValueError):
            value = torch.empty(0)
        if value.shape != (3,) or not torch.isfinite(value).all():
            raise ValueError(f"{path}: 'joints.{name}.device_pts3d' must be 3 finite numbers, "
                             f"got {entry['device_pts3d']!r}")
        rows.append(value)
    return torch.stack(rows)
