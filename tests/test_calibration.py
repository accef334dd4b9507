"""Camera calibration from 3D-2D pairs: synthetic recovery (outliers, points behind, labels past a lens polynomial's
fold), the starts' report, the real EgoBody3M sample. Held-out errors and model choice: test_calibration_heldout.py;
the command: test_calibration_cli.py."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import torch

from epfv2_zoo.data.egobody3m_meta import EGOBODY3M_IMAGE_SIZES, camera_correspondences, read_sequence
from epfv2_zoo.geometry.calibration import CameraFit, FitConfig, fit_camera
from epfv2_zoo.geometry.cameras import get_camera_model
from epfv2_zoo.geometry.rotations import axis_angle_to_matrix, rotation_angle_between
from epfv2_zoo.geometry.transforms import apply_transform, make_transform

F64 = torch.float64
W, H = 640, 480
#: A headset camera looking down-forward and to the side, 5 cm left of the headset origin.
HEADSET_FROM_CAMERA = make_transform(axis_angle_to_matrix(torch.tensor([2.0, 0.3, 0.1], dtype=F64)),
                                     torch.tensor([0.05, -0.02, 0.03], dtype=F64))
CAMERAS = {
    "double_sphere": torch.tensor([300.0, 305.0, 322.0, 236.0, 0.6, 0.55], dtype=F64),
    "kannala_brandt": torch.tensor([280.0, 282.0, 321.0, 238.0, 0.05, -0.01, 0.002, 0.0], dtype=F64),
    "pinhole": torch.tensor([400.0, 402.0, 321.0, 238.0, -0.2, 0.05, 0.001, -0.001, 0.0], dtype=F64),
    # The real sample's side camera (its fit), with tangential and thin-prism terms added.
    "fisheye624": torch.tensor([241.0, 240.4, 321.5, 238.5, -0.0283, 0.1225, -0.1203, 0.0602, -0.0201, 0.0032,
                                -0.0019, 0.0034, 1e-3, -2e-4, 8e-4, -1e-4], dtype=F64),
}


def _synthetic(model: str, n: int = 250, outlier_frac: float = 0.1, behind: int = 40, seed: int = 0):
    """Correspondences of a known camera: pixels over the image, unprojected to depths 0.2-1.5 m.

    The first ``outlier_frac`` of the pixels are replaced by random ones; ``behind`` points lie behind the
    camera (negative depth) with random pixels, as EgoBody3M's projections of such joints are meaningless.
    """
    g = torch.Generator().manual_seed(seed)
    cls = get_camera_model(model)
    pix = torch.rand(3 * n, 2, generator=g, dtype=F64) * torch.tensor([W - 1.0, H - 1.0], dtype=F64)
    rays, ok = cls.unproject(CAMERAS[model], pix)
    keep = ok & (rays[:, 2] > 0.2)  # well in front, so that scaling rays to a depth is well conditioned
    pix, rays = pix[keep][:n], rays[keep][:n]
    depth = 0.2 + 1.3 * torch.rand(n, generator=g, dtype=F64)
    points = apply_transform(HEADSET_FROM_CAMERA, rays / rays[:, 2:] * depth[:, None])
    k = int(outlier_frac * n)
    pix[:k] = torch.rand(k, 2, generator=g, dtype=F64) * torch.tensor([W, H], dtype=F64)
    back = torch.randn(behind, 3, generator=g, dtype=F64)
    back[:, 2] = -back[:, 2].abs() - 0.1
    points = torch.cat([points, apply_transform(HEADSET_FROM_CAMERA, back)])
    pix = torch.cat([pix, torch.rand(behind, 2, generator=g, dtype=F64) * W])
    return points, pix, torch.cat([depth, back[:, 2]]), k


def _assert_recovered(fit: CameraFit, model: str, num_inliers: int) -> None:
    """Same pose, and the same projection over the image (the parameters themselves may trade off)."""
    rot_err = rotation_angle_between(fit.headset_from_camera[:3, :3], HEADSET_FROM_CAMERA[:3, :3])
    assert math.degrees(float(rot_err)) < 0.01
    assert float((fit.headset_from_camera[:3, 3] - HEADSET_FROM_CAMERA[:3, 3]).norm()) < 1e-4
    cls = get_camera_model(model)
    grid = torch.stack(torch.meshgrid(torch.linspace(20, W - 20, 12, dtype=F64), torch.linspace(20, H - 20, 9,
                                                                                               dtype=F64),
                                      indexing="ij"), -1).reshape(-1, 2)
    rays, ok = cls.unproject(CAMERAS[model], grid)
    ok = ok & (rays[:, 2] > 0.25)  # where the data are (rays up to 78 degrees off axis); beyond it extrapolates
    uv, valid = cls.project(fit.params, rays[ok])
    assert valid.all() and ok.sum() > 50
    assert float((uv - grid[ok]).norm(dim=-1).max()) < 0.05
    assert fit.report.median_px < 0.01
    assert fit.report.num_inliers >= num_inliers


def test_double_sphere_recovered_with_outliers_and_points_behind() -> None:
    points, pixels, depths, k = _synthetic("double_sphere")
    lines: list[str] = []
    fit = fit_camera(points, pixels, W, H, model="double_sphere", depths=depths, progress=lines.append)
    assert fit.report.num_points == 250  # the 40 points behind the camera never entered
    _assert_recovered(fit, "double_sphere", 250 - k)
    assert len(lines) == fit.report.num_starts == 4 and "start 1/4" in lines[0]
    # With depths the parameters themselves come back (without, a neighbouring near-equivalent triple
    # fx / xi / alpha can win: see test_double_sphere_recovered_without_depths).
    torch.testing.assert_close(fit.params, CAMERAS["double_sphere"], rtol=1e-5, atol=1e-5)
    assert fit.report.num_inliers <= 250 - k + 3  # the outliers are reported as such


def test_double_sphere_recovered_without_depths() -> None:
    points, pixels, _, k = _synthetic("double_sphere", behind=20, seed=1)
    fit = fit_camera(points, pixels, W, H, model="double_sphere")
    _assert_recovered(fit, "double_sphere", 250 - k)


@pytest.mark.parametrize("model", ["kannala_brandt", "pinhole", "fisheye624"])
def test_other_models_through_the_registry(model: str) -> None:
    points, pixels, depths, k = _synthetic(model, n=150, seed=2)
    fit = fit_camera(points, pixels, W, H, model=model, depths=depths, config=FitConfig(num_starts=1))
    _assert_recovered(fit, model, 150 - k)


def test_bad_input() -> None:
    points, pixels, depths, _ = _synthetic("double_sphere", n=20, behind=0)
    with pytest.raises(ValueError, match="differ in length"):
        fit_camera(points, pixels[:-1], W, H)
    with pytest.raises(ValueError, match=r"points_headset must have shape \(N, 3\)"):
        fit_camera(points[:, :2], pixels, W, H)
    with pytest.raises(ValueError, match="at least 8"):
        fit_camera(points, pixels, W, H, depths=-depths)
    with pytest.raises(ValueError, match="non-finite"):
        fit_camera(points, pixels * float("nan"), W, H)
    with pytest.raises(ValueError, match="unknown camera model"):
        fit_camera(points, pixels, W, H, model="nope")
    with pytest.raises(ValueError, match="fx, fy, cx, cy"):
        fit_camera(points, pixels, W, H, model="ocam")


def test_labels_past_the_lens_fold_are_fitted_and_reported_outside() -> None:
    """Labels made with a polynomial past its fold (projectaria-tools projects without checks, so EgoBody3M's cam2 has
    such labels): the fit sees them through the model's widest domain and recovers the camera; the report counts them
    as outside the field, with the formula's (tiny) error there as the reason."""
    cls = get_camera_model("fisheye624")
    fold = torch.tensor([300.0, 300.0, 321.5, 238.5, -0.25, 0, 0, 0, 0, 0, 1e-3, -2e-3, 2e-3, 0, -1e-3, 0], dtype=F64)
    limit = math.degrees(float(cls.max_angle(fold)))
    assert 66.0 < limit < 66.3  # theta (1 - 0.25 theta^2) folds at sqrt(4 / 3) rad
    g = torch.Generator().manual_seed(3)
    theta = torch.rand(300, generator=g, dtype=F64) * math.radians(80)
    phi = torch.rand(300, generator=g, dtype=F64) * 2 * math.pi
    cam = torch.stack([theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()], -1)
    cam = cam * (0.2 + 1.3 * torch.rand(300, 1, generator=g, dtype=F64))
    pixels, ok = cls.project(fold, cam, domain=cls.widest_domain(fold))
    assert ok.all() and not cls.project(fold, cam)[1].all()
    fit = fit_camera(apply_transform(HEADSET_FROM_CAMERA, cam), pixels, W, H, model="fisheye624", depths=cam[:, 2])
    past = int((theta > cls.max_angle(fold)).sum())
    r = fit.report
    assert past == 39 and r.num_outside == past and r.num_inliers == r.num_inside == 300 - past
    assert r.median_px < 1e-4 and r.outside_formula_median_px < 1e-4
    assert r.inside_max_angle_deg < limit < r.outside_angles_deg[0] and r.outside_angles_deg[1] < 80.0
    assert 0 < r.outside_on_sensor <= past  # past the fold the formula turns back towards the image centre
    torch.testing.assert_close(fit.params, fold, rtol=0, atol=1e-4)
    # The residuals of new points: outside ones carry the formula's error, inside ones the camera's.
    res = fit.residuals(apply_transform(HEADSET_FROM_CAMERA, cam[:10]), pixels[:10])
    assert torch.equal(res.inside, cls.project(fold, cam[:10])[1]) and res.errors.max() < 1e-4


def test_every_start_is_reported() -> None:
    """Each refined start keeps its result; a start is said to agree when its projections match the winner's."""
    points, pixels, depths, _ = _synthetic("kannala_brandt", n=150, outlier_frac=0.0, behind=0, seed=4)
    fit = fit_camera(points, pixels, W, H, model="kannala_brandt", depths=depths, config=FitConfig(num_starts=3))
    r = fit.report
    # Kannala-Brandt has one shape setting: the starts are its three best focal candidates.
    assert r.num_starts == 3 and len({s.initial_median_px for s in r.starts}) == 3
    assert r.starts[r.best_start].max_diff_px == 0.0
    assert r.starts_agree and all(s.final_median_px < 0.01 for s in r.starts)
    far = dataclasses.replace(r.starts[0], max_diff_px=2.0)
    assert not far.agrees(r.start_agreement_px)
    assert not dataclasses.replace(r, starts=(far,) + r.starts[1:]).starts_agree


def test_real_egobody3m_sample(egobody3m_sample_dir: Path) -> None:
    """FISHEYE624 reproduces the shipped projections of every EgoBody3M camera (measured: medians below 0.002 px; cam2
    has 80 of 317 labels past its polynomial's fold at 82 deg); Double Sphere, the old default, does not."""
    frames = read_sequence(egobody3m_sample_dir)
    fits = {}
    for cam in range(4):
        points, pixels, depths = camera_correspondences(frames, cam)
        fits[cam] = fit_camera(points, pixels, *EGOBODY3M_IMAGE_SIZES[cam], model="fisheye624", depths=depths)
        r = fits[cam].report
        assert r.median_px < 0.01 and r.p90_px < 0.01, (cam, r)
        assert r.num_inliers == r.num_inside
    assert [fits[c].report.num_outside for c in range(4)] == [0, 0, 80, 0]
    r2 = fits[2].report
    assert 82.0 < r2.inside_max_angle_deg < r2.outside_angles_deg[0] < 83.0 and r2.outside_formula_median_px < 0.01
    # Where the cameras are: cam0 left (x > 0), cam3 right, both facing outwards; cam1/cam2 face forward.
    pose = {c: f.headset_from_camera for c, f in fits.items()}
    assert pose[0][0, 3] > 0.05 and pose[3][0, 3] < -0.05
    assert pose[0][0, 2] > 0.8 and pose[3][0, 2] < -0.8  # optical axis = third rotation column
    assert pose[1][2, 2] > 0.8 and pose[2][2, 2] > 0.8
    assert pose[1][0, 3] > 0 > pose[2][0, 3]
    points, pixels, depths = camera_correspondences(frames, 2)
    ds = fit_camera(points, pixels, *EGOBODY3M_IMAGE_SIZES[2], model="double_sphere", depths=depths)
    assert ds.report.p90_px > 10.0  # measured 17.6 px
