"""FISHEYE624 (Meta / Aria): against the published equations and projectaria-tools, round trips over the field and
the image, validity masks and the unprojection's convergence check, Aria's parameter layout, ONNX export.

Oracles: a numpy reference written from projectaria-tools' documented FISHEYE624 equations (front hemisphere,
``theta = atan(r / z)`` as there), projectaria-tools itself when its wheel is installed (a test-only dependency:
``pip install --no-deps projectaria-tools``) and Kannala-Brandt for zero tangential / thin-prism terms. The
properties every model shares (gradients by finite differences in float64, float32 round trips, resize / shift, the
optical axis, extreme inputs, parameter checks) run on FISHEYE624 in ``tests/test_cameras_pinhole_kb.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from epfv2_zoo.geometry.cameras import get_camera_model
from epfv2_zoo.geometry.cameras.fisheye624 import fisheye624_from_aria, fisheye624_to_aria

D = torch.float64
F624 = get_camera_model("fisheye624")
KB = get_camera_model("kannala_brandt")
#: A headset-like fisheye (monotonic to 139 degrees off axis) with Aria-sized tangential and thin-prism terms.
HEADSET = [240.0, 243.0, 318.7, 241.2, 0.02, -0.005, 0.001, -0.0002, 1e-5, -1e-6,
           4e-4, -6e-4, 1e-3, -2e-4, -8e-4, 3e-4]
#: Stronger distortion terms (still invertible over the field), fx != fy.
STRONG = [500.0, 480.0, 640.3, 511.6, 0.08, -0.03, 0.01, -0.002, 1e-4, -5e-6,
          3e-3, -2e-3, 4e-3, -1e-3, -3e-3, 2e-3]
CASES = {"headset": HEADSET, "strong": STRONG}


def _params(name: str) -> torch.Tensor:
    return torch.tensor(CASES[name], dtype=D)


def _points(max_angle: float, n: int = 400, seed: int = 1) -> torch.Tensor:
    """Random points ``(n, 3)`` at angles up to ``max_angle`` from +z, 0.3..5 m away, any azimuth."""
    g = torch.Generator().manual_seed(seed)
    theta = torch.rand(n, generator=g, dtype=D) * max_angle
    phi = torch.rand(n, generator=g, dtype=D) * 2 * math.pi
    dist = 0.3 + 4.7 * torch.rand(n, generator=g, dtype=D)
    d = torch.stack([torch.sin(theta) * torch.cos(phi), torch.sin(theta) * torch.sin(phi), torch.cos(theta)], -1)
    return d * dist.unsqueeze(-1)


def _reference_project(p: list[float], pts: np.ndarray) -> np.ndarray:
    """FISHEYE624 written from the published equations (projectaria-tools' FisheyeRadTanThinPrism), z > 0 only.

    ``th = atan(|(x, y) / z|)``, ``th_radial = 1 + sum_i k_i th^(2i+2)``, ``xr_yr = th_radial th / r (x, y) / z``;
    tangential ``2 (xr_yr . p) xr_yr + |xr_yr|^2 p``; thin prism ``(s0 r^2 + s1 r^4, s2 r^2 + s3 r^4)``.
    """
    fx, fy, cx, cy = p[:4]
    k, tang, s = np.array(p[4:10]), np.array(p[10:12]), np.array(p[12:16])
    ab = pts[:, :2] / pts[:, 2:3]
    r = np.linalg.norm(ab, axis=1)
    th = np.arctan(r)
    th_radial = 1.0 + sum(k[i] * th ** (2 * i + 2) for i in range(6))
    xr_yr = (th_radial * np.where(r > 0, th / np.where(r > 0, r, 1.0), 1.0))[:, None] * ab
    rr = (xr_yr ** 2).sum(1, keepdims=True)
    uv = xr_yr + 2.0 * (xr_yr @ tang)[:, None] * xr_yr + rr * tang
    uv = uv + np.concatenate([s[0] * rr + s[1] * rr ** 2, s[2] * rr + s[3] * rr ** 2], axis=1)
    return np.stack([fx * uv[:, 0] + cx, fy * uv[:, 1] + cy], axis=1)


@pytest.mark.parametrize("name", sorted(CASES))
def test_matches_the_published_equations(name: str) -> None:
    params = _params(name)
    pts = _points(math.radians(85.0))
    pixels, valid = F624.project(params, pts)
    assert valid.all()
    np.testing.assert_allclose(pixels.numpy(), _reference_project(CASES[name], pts.numpy()), rtol=0, atol=1e-9)


def test_matches_projectaria_tools() -> None:
    """projectaria-tools' own FISHEYE624 (one focal length: our fx = fy = f), projection and unprojection."""
    calibration = pytest.importorskip("projectaria_tools.core.calibration")
    aria = [240.0] + HEADSET[2:]
    camera = calibration.CameraProjection(calibration.CameraModelType.FISHEYE624, np.array(aria))
    params = fisheye624_from_aria(aria)
    pts = _points(math.radians(85.0), n=200)
    pixels, valid = F624.project(params, pts)
    ref = np.stack([camera.project(x) for x in pts.numpy()])
    assert valid.all()
    np.testing.assert_allclose(pixels.numpy(), ref, rtol=0, atol=1e-9)
    rays, ok = F624.unproject(params, pixels)
    ref_rays = np.stack([camera.unproject(uv) for uv in pixels.numpy()])  # (x/z, y/z, 1)
    ref_rays = ref_rays / np.linalg.norm(ref_rays, axis=1, keepdims=True)
    assert ok.all()
    np.testing.assert_allclose(rays.numpy(), ref_rays, rtol=0, atol=1e-9)


def test_aria_layout_round_trip_and_errors() -> None:
    aria = [240.0] + HEADSET[2:]
    params = fisheye624_from_aria(aria)
    assert params.shape == (16,) and params[0] == params[1] == 240.0
    assert fisheye624_to_aria(params) == pytest.approx(aria, abs=0)
    with pytest.raises(ValueError, match="15 parameters"):
        fisheye624_from_aria(aria[:-1])
    with pytest.raises(ValueError, match="one focal length"):
        fisheye624_to_aria(_params("strong"))
    with pytest.raises(ValueError, match="fx must be > 0"):
        fisheye624_from_aria([-1.0] + aria[1:])


def test_zero_tangential_and_prism_terms_are_kannala_brandt() -> None:
    kb = torch.tensor(HEADSET[:8], dtype=D)
    params = torch.cat([kb, torch.zeros(8, dtype=D)])
    pts = _points(math.radians(110.0))
    torch.testing.assert_close(F624.project(params, pts)[0], KB.project(kb, pts)[0], rtol=0, atol=1e-10)
    assert float(F624.max_angle(params)) == pytest.approx(float(KB.max_angle(kb)))


@pytest.mark.parametrize("name", sorted(CASES))
def test_round_trip_wide_field(name: str) -> None:
    params = _params(name)
    limit = float(F624.max_angle(params))
    assert limit > math.radians(95)  # the round trip covers points behind the camera plane
    pts = _points(0.97 * limit)
    pixels, valid = F624.project(params, pts)
    assert valid.all()
    rays, ok = F624.unproject(params, pixels)
    assert ok.all()
    assert (rays - pts / pts.norm(dim=-1, keepdim=True)).abs().max() < 1e-9
    assert (rays.norm(dim=-1) - 1).abs().max() < 1e-12
    # And pixels -> rays -> pixels over the image (centred on the principal point).
    width, height = 2 * float(params[2]) + 1, 2 * float(params[3]) + 1
    grid = torch.stack(torch.meshgrid(torch.linspace(0, width - 1, 11, dtype=D),
                                      torch.linspace(0, height - 1, 9, dtype=D), indexing="ij"), -1).reshape(-1, 2)
    rays, ok = F624.unproject(params, grid)
    back, ok2 = F624.project(params, rays)
    assert ok.all() and ok2.all()
    torch.testing.assert_close(back, grid, rtol=0, atol=1e-8)










def test_validity_masks_and_unprojection_convergence() -> None:
    # Radial fold: theta_d = theta (1 + k0 theta^2) stops increasing at sqrt(-1 / (3 k0)).
    narrow = torch.tensor([300.0, 300.0, 320.0, 240.0, -0.2] + [0.0] * 11, dtype=D)
    limit = math.sqrt(1 / 0.6)
    assert float(F624.max_angle(narrow)) == pytest.approx(limit, abs=1e-6)

    def at(rad: float) -> list[float]:
        return [math.sin(rad), 0.0, math.cos(rad)]

    pts = torch.tensor([at(limit - 0.01), at(limit + 0.01), [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]], dtype=D)
    assert F624.project(narrow, pts)[1].tolist() == [True, False, False, False]
    theta_d_max = limit * (1 - 0.2 * limit * limit)
    beyond = torch.tensor([[320.0 + 300.0 * 1.01 * theta_d_max, 240.0]], dtype=D)
    rays, ok = F624.unproject(narrow, beyond)
    assert not ok.any() and torch.isfinite(rays).all() and rays[0].tolist() == [0.0, 0.0, 1.0]
    # Tangential fold: with p0 = -0.5 the map's Jacobian det (1 - 3 q_x)(1 - q_x) - ... vanishes near q_x = 1/3.
    folded = torch.tensor([300.0, 300.0, 320.0, 240.0] + [0.0] * 6 + [-0.5, 0.0] + [0.0] * 4, dtype=D)
    pts = torch.tensor([at(0.1), at(0.6)], dtype=D)
    assert F624.project(folded, pts)[1].tolist() == [True, False]
    # A pixel the 2D Newton iteration cannot reach (past the fold's image) is reported, not returned as a ray.
    rays, ok = F624.unproject(folded, torch.tensor([[320.0 + 300.0 * 0.5, 240.0], [330.0, 241.0]], dtype=D))
    assert ok.tolist() == [False, True] and torch.isfinite(rays).all()




def test_params_broadcast_over_cameras() -> None:
    two = torch.stack([_params("headset"), _params("strong")])  # (2, 16)
    pts = _points(1.0, 10).expand(2, 10, 3)
    pixels, valid = F624.project(two, pts)
    assert pixels.shape == (2, 10, 2) and valid.shape == (2, 10)
    torch.testing.assert_close(pixels[1], F624.project(two[1], pts[1])[0])
    rays, ok = F624.unproject(two, pixels)
    assert rays.shape == (2, 10, 3) and ok.all()






def test_projection_exports_to_onnx(tmp_path) -> None:
    """The projection alone through the TorchScript exporter and onnxruntime (the model export: test_calibration)."""
    ort = pytest.importorskip("onnxruntime")

    class Project(torch.nn.Module):
        def forward(self, params: torch.Tensor, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            return F624.project(params, points)

    params = _params("headset").float()
    pts = _points(math.radians(100.0), 64).float()
    path = tmp_path / "project.onnx"
    torch.onnx.export(Project(), (params, pts), str(path), input_names=["params", "points"],
                      output_names=["pixels", "valid"], opset_version=17, dynamo=False)
    pixels, valid = ort.InferenceSession(str(path)).run(None, {"params": params.numpy(), "points": pts.numpy()})
    ref_pixels, ref_valid = F624.project(params, pts)
    assert valid.all() and np.array_equal(valid, ref_valid.numpy())
    np.testing.assert_allclose(pixels, ref_pixels.numpy(), rtol=0, atol=1e-3)
    other = _params("strong").float()  # parameters are an input, not baked in
    pixels, _ = ort.InferenceSession(str(path)).run(None, {"params": other.numpy(), "points": pts.numpy()})
    np.testing.assert_allclose(pixels, F624.project(other, pts)[0].numpy(), rtol=0, atol=1e-3)


def test_rig_file_fields(tmp_path) -> None:
    """A rig file names FISHEYE624's parameters (or lists them in order); it saves, loads and resizes exactly."""
    from epfv2_zoo.geometry.rig import CameraSpec, Rig

    names = F624.param_names
    assert names == ("fx", "fy", "cx", "cy", "k0", "k1", "k2", "k3", "k4", "k5", "p0", "p1", "s0", "s1", "s2", "s3")
    pose = [[1.0, 0, 0, 0.05], [0, 1.0, 0, 0], [0, 0, 1.0, 0.02], [0, 0, 0, 1.0]]
    cam = CameraSpec("left", "fisheye624", dict(zip(names, HEADSET)), 640, 480, pose)
    assert cam.params == tuple(HEADSET)
    for suffix in ("json", "yaml"):
        Rig("aria_like", (cam,)).save(tmp_path / f"rig.{suffix}")
        assert Rig.load(tmp_path / f"rig.{suffix}").cameras[0] == cam
    half = Rig.load(tmp_path / "rig.yaml").resized(320, 240).cameras[0]
    torch.testing.assert_close(half.params_tensor(), F624.resize_params(_params("headset"), 0.5, 0.5))
    with pytest.raises(ValueError, match=r"missing \['s3'\]"):
        CameraSpec("left", "fisheye624", dict(zip(names[:-1], HEADSET)), 640, 480, pose)
