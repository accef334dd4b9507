"""A headset's camera rig as data: per camera a model name, its parameters, image size and pose.

Conventions: ``headset_from_camera`` maps camera-frame points (OpenCV axes: x right, y down, z forward)
to the headset frame (x left, y up, z forward), metres, 4x4 homogeneous. Pixels follow
:mod:`epfv2_zoo.geometry.cameras.base` (pixel centres at integers, image ``[-0.5, W-0.5] x [-0.5, H-0.5]``).
Images are ``width x height`` pixels; ``channels`` is 1 for monochrome headsets.

File format (``.json``, ``.yaml`` or ``.yml``; :meth:`Rig.save` writes it, :meth:`Rig.load` reads it).
Every key below is required except ``channels`` (default 1); unknown keys are errors. ``params`` is a list in
the model's ``param_names`` order, or a mapping from those names to values (all of them)::

    name: my_headset              # free text
    channels: 1                   # image channels (1 = monochrome)
    cameras:                      # the view order V of every batch
      - name: left                # unique within the rig
        model: pinhole            # pinhole | kannala_brandt | fisheye624 | double_sphere | ocam
        params: {fx: 320.0, fy: 320.0, cx: 319.5, cy: 239.5, k1: -0.1, k2: 0.01, p1: 0.0, p2: 0.0, k3: 0.0}
        width: 640                # pixels
        height: 480
        headset_from_camera:      # 4x4, metres; rotation columns = camera axes in the headset frame
          - [-1.0, 0.0, 0.0, 0.05]
          - [0.0, -0.866025, -0.5, 0.0]
          - [0.0, -0.5, 0.866025, 0.02]
          - [0.0, 0.0, 0.0, 1.0]
      - name: right
        model: kannala_brandt
        params: [280.0, 280.0, 319.5, 239.5, 0.02, -0.005, 0.001, 0.0]   # fx, fy, cx, cy, k1..k4
        width: 640
        height: 480
        headset_from_camera:
          - [-0.939693, 0.17101, -0.296198, -0.05]
          - [0.0, -0.866025, -0.5, 0.0]
          - [-0.34202, -0.469846, 0.813798, 0.02]
          - [0.0, 0.0, 0.0, 1.0]

(the same rig ships as ``epfv2_zoo/geometry/example_rig.yaml``). Construction validates everything and
raises ``ValueError`` naming the camera and the field (and the file and key when loading). A rotation written
with a few decimals is accepted within :func:`~epfv2_zoo.geometry.transforms.check_rigid`'s tolerance (1e-4)
and snapped to the nearest rotation (SVD), so ``R^T`` inverts it exactly.

The batched form used by the network and data code, :class:`RigBatch`, and the projection functions
(:func:`project_to_views`, :func:`unproject_from_views`, :func:`normalize_pixels`) live in
:mod:`epfv2_zoo.geometry.rig_batch` and are re-exported here.
"""

from __future__ import annotations

import json
import math
import numbers
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import torch
import yaml

from epfv2_zoo.geometry.cameras import get_camera_model
from epfv2_zoo.geometry.cameras.base import CameraModel
from epfv2_zoo.geometry.rig_batch import (
    Rays,
    RigBatch,
    denormalize_pixels,
    normalize_pixels,
    project_to_views,
    unproject_from_views,
    view_image_size,
)
from epfv2_zoo.geometry.transforms import check_rigid, rigidity_error

CAMERA_KEYS = ("name", "model", "params", "width", "height", "headset_from_camera")
RIG_KEYS = ("name", "cameras", "channels")
RIG_REQUIRED = ("name", "cameras")


def _is_number(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _is_int(x: Any) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _as_list(x: Any) -> Any:
    """Tensors and numpy arrays to nested Python lists; anything else unchanged."""
    return x.tolist() if hasattr(x, "tolist") and not isinstance(x, (list, tuple)) else x


@dataclass(frozen=True)
class CameraSpec:
    """One camera: ``params`` in ``get_camera_model(model).param_names`` order, image size (px), pose.

    ``params`` may be given as a sequence, tensor or a mapping name -> value; ``headset_from_camera`` as a
    4x4 nested sequence or tensor. Both are stored as (nested) tuples of floats, so a spec is hashable and
    JSON-serialisable. Raises ``ValueError`` naming the camera and the field on any invalid input.
    """

    name: str
    model: str
    params: tuple[float, ...]
    width: int
    height: int
    headset_from_camera: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"camera name must be a non-empty string, got {self.name!r}")
        where = f"camera {self.name!r}"
        if not isinstance(self.model, str):
            raise ValueError(f"{where}: field 'model' must be a string, got {self.model!r}")
        try:
            cls = get_camera_model(self.model)
        except ValueError as e:
            raise ValueError(f"{where}: field 'model': {e}") from None
        object.__setattr__(self, "params", _check_params(where, cls, self.params))
        for field in ("width", "height"):
            value = getattr(self, field)
            if not _is_int(value) or value <= 0:
                raise ValueError(f"{where}: field {field!r} must be a positive integer, got {value!r}")
            object.__setattr__(self, field, int(value))
        object.__setattr__(self, "headset_from_camera", _check_pose(where, self.headset_from_camera))

    @property
    def camera_model(self) -> type[CameraModel]:
        """The registered camera-model class."""
        return get_camera_model(self.model)

    def params_tensor(self, dtype: torch.dtype = torch.float64) -> torch.Tensor:
        """``(P,)`` parameters."""
        return torch.tensor(self.params, dtype=dtype)

    def headset_from_camera_tensor(self, dtype: torch.dtype = torch.float64) -> torch.Tensor:
        """``(4, 4)`` camera-to-headset transform (m)."""
        return torch.tensor(self.headset_from_camera, dtype=dtype)

    def resized(self, width: int, height: int) -> CameraSpec:
        """This camera after resizing its image to ``width x height`` px (aspect may change)."""
        p = self.camera_model.resize_params(self.params_tensor(), width / self.width, height / self.height)
        return replace(self, params=p.tolist(), width=width, height=height)

    def padded(self, left: int = 0, top: int = 0, right: int = 0, bottom: int = 0) -> CameraSpec:
        """This camera after padding its image by the given pixels on each side."""
        p = self.camera_model.shift_params(self.params_tensor(), left, top)
        return replace(self, params=p.tolist(), width=self.width + left + right, height=self.height + top + bottom)

    def cropped(self, left: int, top: int, width: int, height: int) -> CameraSpec:
        """This camera after cropping the ``width x height`` window whose top-left pixel is ``(left, top)``."""
        p = self.camera_model.shift_params(self.params_tensor(), -left, -top)
        return replace(self, params=p.tolist(), width=width, height=height)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/YAML-ready dict (params as a list in model order)."""
        return {
            "name": self.name,
            "model": self.model,
            "params": list(self.params),
            "width": self.width,
            "height": self.height,
            "headset_from_camera": [list(row) for row in self.headset_from_camera],
        }


def _check_params(where: str, cls: type[CameraModel], params: Any) -> tuple[float, ...]:
    names = cls.param_names
    params = _as_list(params)
    if isinstance(params, Mapping):
        missing = [n for n in names if n not in params]
        unknown = [k for k in params if k not in names]
        if missing or unknown:
            raise ValueError(
                f"{where}: field 'params': {cls.name} needs exactly {list(names)}; missing {missing}, unknown {unknown}"
            )
        params = [params[n] for n in names]
    if not isinstance(params, (list, tuple)) or not all(_is_number(v) for v in params):
        raise ValueError(f"{where}: field 'params' must be a list of numbers, got {params!r}")
    if len(params) != len(names):
        raise ValueError(
            f"{where}: field 'params': {cls.name} expects {len(names)} parameters {list(names)}, got {len(params)}"
        )
    values = tuple(float(v) for v in params)
    bad = [n for n, v in zip(names, values) if not math.isfinite(v)]
    if bad:
        raise ValueError(f"{where}: field 'params': non-finite values for {bad}")
    try:
        cls.validate_params(torch.tensor(values, dtype=torch.float64))
    except ValueError as e:
        raise ValueError(f"{where}: field 'params': {e}") from None
    return values


def _check_pose(where: str, pose: Any) -> tuple[tuple[float, ...], ...]:
    field = f"{where}: field 'headset_from_camera'"
    pose = _as_list(pose)
    ok = isinstance(pose, (list, tuple)) and len(pose) == 4 and all(
        isinstance(row, (list, tuple)) and len(row) == 4 and all(_is_number(v) for v in row) for row in pose
    )
    if not ok:
        raise ValueError(f"{field} must be a 4x4 nested list of numbers, got {pose!r}")
    values = tuple(tuple(float(v) for v in row) for row in pose)
    matrix = torch.tensor(values, dtype=torch.float64)
    check_rigid(matrix, name=field)
    if rigidity_error(matrix) > 1e-12:
        # A hand-written rotation (a few decimals) passes check_rigid's tolerance; snap it to the nearest
        # rotation so that R^T is its exact inverse. Already-rigid input is kept bit for bit (round trips).
        u, _, vh = torch.linalg.svd(matrix[:3, :3])
        matrix[:3, :3] = u @ vh
        matrix[3] = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64)
        values = tuple(tuple(row) for row in matrix.tolist())
    return values


@dataclass(frozen=True)
class Rig:
    """A named set of cameras (the view order of every batch) and the image channel count."""

    name: str
    cameras: tuple[CameraSpec, ...]
    channels: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ValueError(f"rig name must be a string, got {self.name!r}")
        cams = tuple(self.cameras) if isinstance(self.cameras, (list, tuple)) else None
        if not cams or not all(isinstance(c, CameraSpec) for c in cams):
            raise ValueError(f"rig {self.name!r}: field 'cameras' must be a non-empty list of CameraSpec")
        names = [c.name for c in cams]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"rig {self.name!r}: field 'cameras': duplicate camera names {dupes}")
        if not _is_int(self.channels) or self.channels <= 0:
            raise ValueError(f"rig {self.name!r}: field 'channels' must be a positive integer, got {self.channels!r}")
        object.__setattr__(self, "cameras", cams)

    @property
    def num_views(self) -> int:
        """Number of cameras V."""
        return len(self.cameras)

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cameras)

    def resized(self, width: int, height: int) -> Rig:
        """The rig for images all resized to ``width x height`` px (each camera scaled by its own ratio)."""
        return replace(self, cameras=tuple(c.resized(width, height) for c in self.cameras))

    def padded(self, left: int = 0, top: int = 0, right: int = 0, bottom: int = 0) -> Rig:
        """The rig for images all padded by the given pixels on each side."""
        return replace(self, cameras=tuple(c.padded(left, top, right, bottom) for c in self.cameras))

    def cropped(self, left: int, top: int, width: int, height: int) -> Rig:
        """The rig for images all cropped to the same ``width x height`` window at ``(left, top)``."""
        return replace(self, cameras=tuple(c.cropped(left, top, width, height) for c in self.cameras))

    def to_batch(self, batch_size: int = 1, dtype: torch.dtype = torch.float32,
                 device: torch.device | str | None = None) -> RigBatch:
        """This rig repeated ``batch_size`` times as a :class:`RigBatch`."""
        return RigBatch.from_rigs([self] * batch_size, dtype=dtype, device=device)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/YAML-ready dict in the file format of the module docstring."""
        return {"name": self.name, "channels": self.channels, "cameras": [c.to_dict() for c in self.cameras]}

    @classmethod
    def from_dict(cls, data: Any, source: str = "rig") -> Rig:
        """Parse the file format; ``ValueError`` naming ``source`` (e.g. the file) and the key on bad input."""
        _check_keys(source, data, RIG_KEYS, RIG_REQUIRED)
        cams = data["cameras"]
        if not isinstance(cams, list):
            raise ValueError(f"{source}: key 'cameras' must be a list, got {type(cams).__name__}")
        specs = []
        for i, cam in enumerate(cams):
            where = f"{source}: cameras[{i}]"
            _check_keys(where, cam, CAMERA_KEYS, CAMERA_KEYS)
            try:
                specs.append(CameraSpec(**cam))
            except ValueError as e:
                raise ValueError(f"{where}: {e}") from None
        try:
            return cls(name=data["name"], cameras=tuple(specs), channels=data.get("channels", 1))
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None

    def save(self, path: str | Path) -> None:
        """Write ``.json``, ``.yaml`` or ``.yml`` (chosen by suffix)."""
        path = Path(path)
        fmt = _format_of(path)
        if fmt == "json":
            text = json.dumps(self.to_dict(), indent=2) + "\n"
        else:
            text = yaml.dump(self.to_dict(), Dumper=_FlowListDumper, sort_keys=False)
        path.write_text(text)

    @classmethod
    def load(cls, path: str | Path) -> Rig:
        """Read a rig file written by :meth:`save` or by hand (format: module docstring)."""
        path = Path(path)
        fmt = _format_of(path)
        text = path.read_text()
        try:
            data = json.loads(text) if fmt == "json" else yaml.safe_load(text)
        except (json.JSONDecodeError, yaml.YAMLError) as e:
            raise ValueError(f"{path}: not valid {fmt.upper()}: {e}") from None
        return cls.from_dict(data, source=str(path))


def _check_keys(where: str, data: Any, allowed: Sequence[str], required: Sequence[str]) -> None:
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a mapping with keys {list(allowed)}, got {type(data).__name__}")
    missing = [k for k in required if k not in data]
    if missing:
        raise ValueError(f"{where}: missing key(s) {missing}")
    unknown = [k for k in data if k not in allowed]
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: {list(allowed)}")


def _format_of(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".json":
        return "json"
    if suffix in (".yaml", ".yml"):
        return "yaml"
    raise ValueError(f"{path}: rig files must end in .json, .yaml or .yml")


class _FlowListDumper(yaml.SafeDumper):
    """Writes lists of scalars on one line (``[fx, fy, ...]``, matrix rows), everything else in block style."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(not isinstance(v, (list, tuple, dict)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_FlowListDumper.add_representer(list, _represent_list)

#: The example rig shipped with the package (the module docstring's example).
EXAMPLE_RIG_PATH = Path(__file__).with_name("example_rig.yaml")

__all__ = [
    "CameraSpec",
    "EXAMPLE_RIG_PATH",
    "Rays",
    "Rig",
    "RigBatch",
    "denormalize_pixels",
    "normalize_pixels",
    "project_to_views",
    "unproject_from_views",
    "view_image_size",
]
