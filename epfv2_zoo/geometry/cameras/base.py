"""The camera-model contract shared by every model in ``epfv2_zoo.geometry.cameras``.

Conventions:

* Camera frame: OpenCV axes (x right, y down, z forward), metres.
* Pixels: ``(u, v)`` with u along image width and v along height; pixel *centres* sit at integer
  coordinates (OpenCV's convention), so the image spans ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``.
* A model is stateless: its parameters are a tensor ``(..., P)`` whose last axis follows
  ``param_names``. Leading axes of ``params`` broadcast against the leading axes of the points, with
  the point axis ``N`` in between: ``params (..., P)`` with ``points (..., N, 3)``.
* ``project`` returns a validity mask that is False for points behind the camera or outside the model's
  domain (it never returns NaN: invalid points get finite placeholder pixels). Image-bounds checks are
  separate (:func:`in_image`), because a projection may be valid but outside the sensor.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import torch

Tensor = torch.Tensor


class CameraModel(ABC):
    """Abstract camera model: a name, parameter names, and differentiable project / unproject."""

    #: Registry name, e.g. ``"pinhole"``, ``"kannala_brandt"``, ``"double_sphere"``, ``"ocam"``.
    name: ClassVar[str]
    #: Names of the entries of the parameter vector, in order.
    param_names: ClassVar[tuple[str, ...]]

    @classmethod
    def num_params(cls) -> int:
        return len(cls.param_names)

    @classmethod
    @abstractmethod
    def project(cls, params: Tensor, points_cam: Tensor) -> tuple[Tensor, Tensor]:
        """Camera-frame points ``(..., N, 3)`` (m) to pixels ``(..., N, 2)`` and validity ``(..., N)`` bool."""

    @classmethod
    def domain(cls, params: Tensor) -> Tensor | None:
        """``project``'s validity constants that depend on the parameters alone, ``(...)``, or None (the default).

        A model that returns a tensor here (e.g. the pinhole's monotonic radius, a grid search) also accepts it back
        as ``project(params, points, domain=...)``: a rig's projection (``geometry.rig_batch.ViewProjector``) computes
        it once instead of on every call.
        """
        return None

    @classmethod
    def widest_domain(cls, params: Tensor) -> Tensor | None:
        """A ``domain`` ``(...)`` with the parameter-dependent limit lifted to the model's fixed cap, or None (models
        without one).

        ``project(params, points, domain=widest_domain(params))`` evaluates the model's formula past the angle where
        its polynomial folds back. A calibration fit uses it so that a point past a fold still pulls the coefficients
        (under the model's own domain it would be invalid, with zero gradient, and could never be won back); its
        reports use the model's own domain.
        """
        return None

    @classmethod
    @abstractmethod
    def unproject(cls, params: Tensor, pixels: Tensor) -> tuple[Tensor, Tensor]:
        """Pixels ``(..., N, 2)`` to unit rays ``(..., N, 3)`` in the camera frame and validity ``(..., N)``."""

    @classmethod
    @abstractmethod
    def validate_params(cls, params: Tensor) -> None:
        """Raise ``ValueError`` with a clear message if ``params (..., P)`` are not a usable camera."""

    @classmethod
    @abstractmethod
    def resize_params(cls, params: Tensor, scale_x: float, scale_y: float) -> Tensor:
        """Parameters of the same camera after resizing its image by ``(scale_x, scale_y)``.

        Pixel-centre convention: ``u' = (u + 0.5) * scale_x - 0.5`` (and likewise for v).
        """

    @classmethod
    @abstractmethod
    def shift_params(cls, params: Tensor, du: float, dv: float) -> Tensor:
        """Parameters after moving the image origin so that old pixel ``(u, v)`` becomes ``(u + du, v + dv)``

        (padding on the left/top by ``du``/``dv`` pixels, or cropping with negative values).
        """


CAMERA_MODELS: dict[str, type[CameraModel]] = {}


def register_camera_model(cls: type[CameraModel]) -> type[CameraModel]:
    """Class decorator adding a model to :data:`CAMERA_MODELS` under ``cls.name``."""
    if cls.name in CAMERA_MODELS:
        raise ValueError(f"camera model {cls.name!r} registered twice")
    CAMERA_MODELS[cls.name] = cls
    return cls


def get_camera_model(name: str) -> type[CameraModel]:
    """Look a camera model up by name, with a clear error listing the known ones."""
    try:
        return CAMERA_MODELS[name]
    except KeyError:
        raise ValueError(f"unknown camera model {name!r}; known: {sorted(CAMERA_MODELS)}") from None


def check_param_shape(cls: type[CameraModel], params: Tensor) -> None:
    """Raise ``ValueError`` unless ``params`` ends in ``cls.num_params()`` and is finite."""
    if params.shape[-1] != cls.num_params():
        raise ValueError(
            f"{cls.name} expects {cls.num_params()} parameters {cls.param_names}, got shape {tuple(params.shape)}"
        )
    # A compiled tracker's graph cannot branch on values; its rig was checked when it was built (the rig's own
    # parameters, constant for the tracker's life, went through this check in its eager warm-up step).
    if not torch.compiler.is_compiling() and not torch.isfinite(params).all():
        raise ValueError(f"{cls.name} parameters contain non-finite values")


def in_image(pixels: Tensor, width: Tensor | float, height: Tensor | float) -> Tensor:
    """Whether pixels ``(..., N, 2)`` lie on the sensor ``[-0.5, W-0.5] x [-0.5, H-0.5]``; ``(..., N)`` bool.

    ``width`` / ``height`` are scalars or tensors broadcasting against ``(...)`` (one size per camera).
    """
    w = torch.as_tensor(width, dtype=pixels.dtype, device=pixels.device)
    h = torch.as_tensor(height, dtype=pixels.dtype, device=pixels.device)
    if w.dim() > 0:
        w = w.unsqueeze(-1)
    if h.dim() > 0:
        h = h.unsqueeze(-1)
    u, v = pixels[..., 0], pixels[..., 1]
    return (u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5)
