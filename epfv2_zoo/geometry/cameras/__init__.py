"""Camera models: pinhole (+ radial-tangential), Kannala-Brandt (OpenCV fisheye), Meta's FISHEYE624, Double Sphere,
OCamCalib.

Every model follows :class:`~epfv2_zoo.geometry.cameras.base.CameraModel`; look one up by name with
:func:`get_camera_model`.
"""

# Imported for their registration in CAMERA_MODELS.
from epfv2_zoo.geometry.cameras import double_sphere, fisheye624, kannala_brandt, ocam, pinhole  # noqa: F401
from epfv2_zoo.geometry.cameras.base import CAMERA_MODELS, CameraModel, get_camera_model, in_image

__all__ = ["CAMERA_MODELS", "CameraModel", "get_camera_model", "in_image"]
