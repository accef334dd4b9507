"""Pinhole (OpenCV radial-tangential) and Kannala-Brandt (OpenCV fisheye) camera models, and the properties FISHEYE624
(Kannala-Brandt's theta polynomial plus tangential and thin-prism terms) shares with them.

Oracles: ``cv2.projectPoints`` / ``cv2.fisheye.projectPoints`` for projection, closed-form monotonic limits,
and finite differences (``torch.autograd.gradcheck``) in float64. FISHEYE624's own oracles (its published equations,
projectaria-tools): ``tests/test_cameras_fisheye624.py``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from epfv2_zoo.geometry.cameras import get_camera_model
from epfv2_zoo.geometry.cameras.radial import monotonic_limit

D = torch.float64
PINHOLE = ("pinhole", [500.0, 510.0, 320.3, 240.7, -0.28, 0.09, 1e-3, -5e-4, -0.015])
PINHOLE_IDEAL = ("pinhole", [400.0, 400.0, 319.5, 239.5, 0.0, 0.0, 0.0, 0.0, 0.0])
KB = ("kannala_brandt", [300.0, 305.0, 320.2, 240.9, 0.02, -0.005, 0.001, -0.0002])
#: Strong tangential / thin-prism terms (invertible over the field, monotonic to 118 degrees), fx != fy.
FISHEYE624 = ("fisheye624", [500.0, 480.0, 640.3, 511.6, 0.08, -0.03, 0.01, -0.002, 1e-4, -5e-6,
                             3e-3, -2e-3, 4e-3, -1e-3, -3e-3, 2e-3])
CASES = [PINHOLE, PINHOLE_IDEAL, KB, FISHEYE624]
IDS = ["pinhole", "pinhole_ideal", "kannala_brandt", "fisheye624"]


def _model(case):
    name, params = case
    return get_camera_model(name), torch.tensor(params, dtype=D)


def _max_angle(cls, params: torch.Tensor) -> float:
    """The model's valid angle to the optical axis (rad)."""
    if cls.name == "pinhole":
        return math.atan(cls.max_radius(params).item())
    return cls.max_angle(params).item()


def _points(max_angle: float, n: int = 400) -> torch.Tensor:
    """Random points ``(n, 3)`` at angles up to ``max_angle`` from +z, depths 0.3..5 m, any azimuth."""
    g = torch.Generator().manual_seed(1)
    theta = torch.rand(n, generator=g, dtype=D) * max_angle
    phi = torch.rand(n, generator=g, dtype=D) * 2 * math.pi
    dist = 0.3 + 4.7 * torch.rand(n, generator=g, dtype=D)
    d = torch.stack([torch.sin(theta) * torch.cos(phi), torch.sin(theta) * torch.sin(phi), torch.cos(theta)], -1)
    return d * dist.unsqueeze(-1)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_round_trip_wide_field(case) -> None:
    cls, params = _model(case)
    limit = _max_angle(cls, params)
    pts = _points(0.98 * limit)
    pixels, valid = cls.project(params, pts)
    assert valid.all()
    rays, ok = cls.unproject(params, pixels)
    assert ok.all()
    expected = pts / pts.norm(dim=-1, keepdim=True)
    assert (rays - expected).abs().max() < 1e-6
    assert (rays.norm(dim=-1) - 1).abs().max() < 1e-12


def test_kb_field_of_view_goes_behind_the_camera() -> None:
    cls, params = _model(KB)
    assert _max_angle(cls, params) > math.radians(120)  # the round trip above covers theta > 90 deg


def test_round_trip_float32() -> None:
    for case in CASES:
        cls, params = _model(case)
        pts = _points(0.9 * _max_angle(cls, params), 64).float()
        pixels, valid = cls.project(params.float(), pts)
        rays, ok = cls.unproject(params.float(), pixels)
        assert valid.all() and ok.all()
        assert (rays - pts / pts.norm(dim=-1, keepdim=True)).abs().max() < 1e-4


def test_pinhole_matches_opencv() -> None:
    cls, params = _model(PINHOLE)
    pts = _points(0.98 * _max_angle(cls, params))
    pixels, valid = cls.project(params, pts)
    k = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1]], dtype=np.float64)
    ref, _ = cv2.projectPoints(pts.numpy(), np.zeros(3), np.zeros(3), k, params[4:].numpy())
    ref = torch.from_numpy(ref[:, 0])
    assert valid.all()
    assert torch.allclose(pixels, ref, rtol=1e-9, atol=1e-6)


def test_kannala_brandt_matches_opencv_fisheye() -> None:
    cls, params = _model(KB)
    pts = _points(math.radians(89.0))  # OpenCV's fisheye model divides by z: front hemisphere only
    pixels, valid = cls.project(params, pts)
    k = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1]], dtype=np.float64)
    ref, _ = cv2.fisheye.projectPoints(pts.numpy()[:, None], np.zeros(3), np.zeros(3), k, params[4:].numpy())
    ref = torch.from_numpy(ref[:, 0])
    assert valid.all()
    assert torch.allclose(pixels, ref, rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_gradcheck_project(case) -> None:
    cls, params = _model(case)
    pts = _points(0.9 * _max_angle(cls, params), 6)
    pts = torch.cat([pts, torch.tensor([[0.0, 0.0, 2.0]], dtype=D)])  # on the optical axis
    p = params.clone().requires_grad_(True)
    x = pts.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda a, b: cls.project(a, b)[0], (p, x))


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_gradcheck_unproject(case) -> None:
    cls, params = _model(case)
    pixels, _ = cls.project(params, _points(0.9 * _max_angle(cls, params), 6))
    pixels = torch.cat([pixels, params[2:4].unsqueeze(0)])  # the principal point
    p = params.clone().requires_grad_(True)
    u = pixels.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda a, b: cls.unproject(a, b)[0], (p, u))


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_optical_axis_and_camera_centre_are_nan_free(case) -> None:
    cls, params = _model(case)
    p = params.clone().requires_grad_(True)
    pts = torch.tensor([[0.0, 0.0, 1.5], [0.0, 0.0, 0.0], [0.0, 0.0, -1.0]], dtype=D, requires_grad=True)
    pixels, valid = cls.project(p, pts)
    assert valid.tolist() == [True, False, False]
    assert torch.allclose(pixels, params[2:4].expand(3, 2))
    pixels.sum().backward()
    assert torch.isfinite(pts.grad).all() and torch.isfinite(p.grad).all()
    # On the axis du/dx = fx / z (both models are pinhole-like to first order there).
    assert torch.allclose(pts.grad[0], torch.tensor([params[0] / 1.5, params[1] / 1.5, 0.0], dtype=D))
    u = params[2:4].clone().unsqueeze(0).requires_grad_(True)
    rays, ok = cls.unproject(p, u)
    assert ok.all() and torch.allclose(rays, torch.tensor([[0.0, 0.0, 1.0]], dtype=D))
    rays.sum().backward()
    assert torch.isfinite(u.grad).all()


def test_kb_axis_series_matches_opencv_nearby() -> None:
    """Values and point Jacobians just inside (Taylor series) and just outside (exact formula) the near-axis
    threshold agree with OpenCV's fisheye projection and its analytic Jacobian (d pixel / d tvec: columns 11..13, after f, c, k, rvec)."""
    cls, params = _model(KB)
    k = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1]], dtype=np.float64)
    z = 2.0
    for ratio in (0.3e-4, 0.9e-4, 1.1e-4, 1e-3):  # (OpenCV's own Jacobian is degenerate at ratio 0)
        q = torch.tensor([[ratio * z, 0.5 * ratio * z, z]], dtype=D)
        ref, ref_jac = cv2.fisheye.projectPoints(q.numpy()[:, None], np.zeros(3), np.zeros(3), k, params[4:].numpy())
        assert np.allclose(cls.project(params, q)[0].numpy(), ref[:, 0], rtol=0, atol=1e-9)
        jac = torch.autograd.functional.jacobian(lambda x: cls.project(params, x)[0], q)[0, :, 0, :]
        assert np.allclose(jac.numpy(), ref_jac[:, 11:14], rtol=1e-7, atol=1e-7), ratio


def test_monotonic_limits_match_closed_forms() -> None:
    # theta_d = theta (1 + k1 theta^2): derivative 1 + 3 k1 theta^2 = 0 at theta = sqrt(-1 / (3 k1)).
    kb = get_camera_model("kannala_brandt")
    params = torch.tensor([300.0, 300.0, 320.0, 240.0, -0.2, 0.0, 0.0, 0.0], dtype=D)
    assert abs(kb.max_angle(params).item() - math.sqrt(1 / 0.6)) < 1e-6
    assert kb.max_angle(torch.tensor(KB[1], dtype=D)).item() > math.radians(120)
    assert kb.max_angle(torch.tensor([300.0, 300.0, 320.0, 240.0] + [0.0] * 4, dtype=D)).item() == pytest.approx(math.pi)
    pin = get_camera_model("pinhole")
    params = torch.tensor([500.0, 500.0, 320.0, 240.0, -0.3, 0.0, 0.0, 0.0, 0.0], dtype=D)
    assert abs(pin.max_radius(params).item() - math.sqrt(1 / 0.9)) < 1e-6
    # A batch of cameras gives one limit each.
    coeffs = torch.tensor([[-0.2, 0.0], [-0.1, 0.0]], dtype=D)
    assert torch.allclose(monotonic_limit(coeffs, math.pi), torch.tensor([1 / 0.6, 1 / 0.3], dtype=D).sqrt())


def test_pinhole_validity_mask() -> None:
    cls = get_camera_model("pinhole")
    params = torch.tensor([500.0, 500.0, 320.0, 240.0, -0.3, 0.0, 0.0, 0.0, 0.0], dtype=D)
    r_max = math.sqrt(1 / 0.9)
    pts = torch.tensor([
        [0.1, 0.2, 1.0],          # in front: valid
        [0.1, 0.2, -1.0],         # behind: invalid
        [0.1, 0.2, 0.0],          # in the camera plane: invalid
        [0.95 * r_max, 0.0, 1.0],  # inside the monotonic range: valid
        [1.3 * r_max, 0.0, 1.0],   # past it: invalid (its pixel would fold back towards the centre)
    ], dtype=D)
    pixels, valid = cls.project(params, pts)
    assert valid.tolist() == [True, False, False, True, False]
    assert torch.isfinite(pixels).all()
    # The fold-back the mask guards against: radius 1.3 r_max distorts to less than 0.95 r_max does.
    fold = lambda r: r * (1 - 0.3 * r * r)  # noqa: E731
    assert fold(1.3 * r_max) < fold(0.95 * r_max)
    # Unprojection: a pixel beyond the image of the monotonic range has no ray.
    beyond = torch.tensor([[320.0 + 500.0 * 1.05 * fold(r_max), 240.0]], dtype=D)
    rays, ok = cls.unproject(params, beyond)
    assert not ok.any() and torch.isfinite(rays).all()


def test_kb_validity_mask() -> None:
    cls = get_camera_model("kannala_brandt")
    narrow = torch.tensor([300.0, 300.0, 320.0, 240.0, -0.2, 0.0, 0.0, 0.0], dtype=D)  # monotonic to 74 deg
    wide = torch.tensor(KB[1], dtype=D)  # monotonic beyond 120 deg

    def at(deg: float) -> list[float]:
        a = math.radians(deg)
        return [math.sin(a), 0.0, math.cos(a)]

    pts = torch.tensor([at(60), at(80), at(100), [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]], dtype=D)
    assert cls.project(narrow, pts)[1].tolist() == [True, False, False, False, False]
    assert cls.project(wide, pts)[1].tolist() == [True, True, True, False, False]
    theta_d_max = math.sqrt(1 / 0.6) * (1 - 0.2 / 0.6)
    beyond = torch.tensor([[320.0 + 300.0 * 1.01 * theta_d_max, 240.0]], dtype=D)
    rays, ok = cls.unproject(narrow, beyond)
    assert not ok.any() and torch.isfinite(rays).all()


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_resize_and_shift_consistency(case) -> None:
    cls, params = _model(case)
    pts = _points(0.9 * _max_angle(cls, params), 50)
    pixels, _ = cls.project(params, pts)
    sx, sy = 0.4, 0.55
    resized, _ = cls.project(cls.resize_params(params, sx, sy), pts)
    expected = torch.stack([(pixels[:, 0] + 0.5) * sx - 0.5, (pixels[:, 1] + 0.5) * sy - 0.5], -1)
    assert torch.allclose(resized, expected, atol=1e-9)
    shifted, _ = cls.project(cls.shift_params(params, 7.0, -3.0), pts)
    assert torch.allclose(shifted, pixels + torch.tensor([7.0, -3.0], dtype=D), atol=1e-9)
    rays, _ = cls.unproject(cls.resize_params(params, sx, sy), expected)
    assert torch.allclose(rays, pts / pts.norm(dim=-1, keepdim=True), atol=1e-9)
    assert torch.equal(params, _model(case)[1])  # inputs untouched


def test_params_broadcast_over_cameras() -> None:
    cls, params = _model(PINHOLE)
    two = torch.stack([params, cls.resize_params(params, 0.5, 0.5)])  # (2, P)
    pts = _points(0.5, 10).expand(2, 10, 3)
    pixels, valid = cls.project(two, pts)
    assert pixels.shape == (2, 10, 2) and valid.shape == (2, 10)
    assert torch.allclose(pixels[1], cls.project(two[1], pts[1])[0])


@pytest.mark.parametrize("case", [PINHOLE, KB, FISHEYE624], ids=["pinhole", "kannala_brandt", "fisheye624"])
def test_validate_params(case) -> None:
    cls, good = _model(case)
    cls.validate_params(good)
    bad_fx = good.clone()
    bad_fx[0] = -1.0
    with pytest.raises(ValueError, match="fx"):
        cls.validate_params(bad_fx)
    bad_fy = good.clone()
    bad_fy[1] = 0.0
    with pytest.raises(ValueError, match="fy"):
        cls.validate_params(bad_fy)
    nan = good.clone()
    nan[5] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        cls.validate_params(nan)
    with pytest.raises(ValueError, match="expects"):
        cls.validate_params(good[:-1])


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_extreme_inputs_float32_stay_finite(case) -> None:
    """Far, tiny, grazing and zero points (and far-off pixels) give finite values and gradients in float32."""
    cls, params = _model(case)
    params = params.float().requires_grad_(True)
    pts = torch.tensor([[1e6, 0, 1e-7], [1e-30, 0, 1], [0, 1e-30, -1], [1e20, 1e20, 1e20], [0, 0, 1e-30],
                        [1e30, 0, 1e-6], [0, 0, 0], [1.0, 2.0, 3.0]], requires_grad=True)
    pixels, valid = cls.project(params, pts)
    pixels.sum().backward()
    assert torch.isfinite(pixels).all() and torch.isfinite(pts.grad).all() and torch.isfinite(params.grad).all()
    assert valid[[1, 3, 4, 7]].all() and not valid[6]  # direction is what counts; the centre has none
    u = torch.tensor([[1e5, 1e5], [320.0, 240.0], [-1e9, 3.0]], requires_grad=True)
    rays, ok = cls.unproject(params, u)
    rays.sum().backward()
    assert torch.isfinite(rays).all() and torch.isfinite(u.grad).all() and ok[1] and not ok[2]
