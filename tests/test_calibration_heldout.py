"""Held-out calibration errors: contiguous folds over frames, no leak from the held-out frames into their fit, the
choice of camera model (fewer parameters on a tie, families that cannot win skipped), and the check that several
sequences share one rig."""

from __future__ import annotations

import math

import pytest
import torch

from epfv2_zoo.geometry.calibration import Residuals
from epfv2_zoo.geometry.calibration_auto import calibrate_camera, fittable_models
from epfv2_zoo.geometry.calibration_heldout import HeldOut, choose_model, contiguous_folds, cross_validate
from epfv2_zoo.geometry.calibration_sequences import check_shared_rig, depth_plane
from epfv2_zoo.geometry.cameras import get_camera_model
from epfv2_zoo.geometry.rotations import axis_angle_to_matrix
from epfv2_zoo.geometry.transforms import apply_transform, make_transform

F64 = torch.float64
W, H = 640, 480
KB = torch.tensor([240.0, 242.0, 321.0, 238.0, 0.05, -0.01, 0.002, 0.0], dtype=F64)
HEADSET_FROM_CAMERA = make_transform(axis_angle_to_matrix(torch.tensor([2.0, 0.3, 0.1], dtype=F64)),
                                     torch.tensor([0.05, -0.02, 0.03], dtype=F64))


def _frames(num_frames: int = 20, per_frame: int = 15, seed: int = 0, pose: torch.Tensor = HEADSET_FROM_CAMERA):
    """Correspondences of the Kannala-Brandt camera ``KB``: points up to 78 deg off its axis, ``per_frame`` a frame.

    Returns ``points (N, 3)`` headset frame, ``pixels (N, 2)``, ``depths (N,)`` and ``frame (N,)`` index.
    """
    g = torch.Generator().manual_seed(seed)
    n = num_frames * per_frame
    theta = torch.rand(n, generator=g, dtype=F64) * math.radians(78.0)
    phi = torch.rand(n, generator=g, dtype=F64) * 2 * math.pi
    cam = torch.stack([theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()], -1)
    cam = cam * (0.2 + 1.3 * torch.rand(n, 1, generator=g, dtype=F64))
    pixels, ok = get_camera_model("kannala_brandt").project(KB, cam)
    assert ok.all()
    frame = torch.arange(num_frames).repeat_interleave(per_frame)
    return apply_transform(pose, cam), pixels, cam[:, 2], frame


def _point_folds(frame: torch.Tensor, num_frames: int, num_folds: int) -> torch.Tensor:
    return torch.tensor(contiguous_folds([num_frames], num_folds)[0])[frame]


def test_contiguous_folds() -> None:
    assert contiguous_folds([10], 5) == [[0, 0, 1, 1, 2, 2, 3, 3, 4, 4]]
    # Each sequence in contiguous blocks of sizes differing by at most one; fold f holds block f of every sequence.
    assert contiguous_folds([7, 5], 3) == [[0, 0, 0, 1, 1, 2, 2], [0, 0, 1, 1, 2]]
    with pytest.raises(ValueError, match="at least 2 folds"):
        contiguous_folds([10], 1)
    with pytest.raises(ValueError, match="sequence 1 has 3 frames, fewer than the 5 folds"):
        contiguous_folds([10, 3], 5)


def test_heldout_errors_come_from_fits_that_did_not_see_the_fold() -> None:
    """Fold 2's labels moved by 6 px: its held-out error is those 6 px (the fit of the other folds never saw them),
    the other folds' stay at the exact labels' level."""
    points, pixels, depths, frame = _frames()
    folds = _point_folds(frame, 20, 5)
    moved = pixels.clone()
    moved[folds == 2, 0] += 6.0
    held = cross_validate(points, moved, depths, folds, W, H, "kannala_brandt")
    assert held.num_folds == 5 and held.num_points == held.num_inside == 300
    err = held.residuals.errors
    assert abs(float(err[folds == 2].median()) - 6.0) < 0.2
    assert float(err[folds != 2].max()) < 0.05
    torch.testing.assert_close(held.residuals.pixels, moved)  # in the input order
    assert held.p90_px == pytest.approx(float(torch.quantile(err, 0.9)))


def _held(p90: float, median: float = 0.0) -> HeldOut:
    empty = torch.zeros(0)
    res = Residuals(pixels=empty, projected=empty, inside=empty.bool(), errors=empty, angles_deg=empty)
    return HeldOut(num_folds=5, residuals=res, median_px=median, p90_px=p90, formula_median_px=median,
                   formula_p90_px=p90)


def test_choose_model_best_heldout_fewer_parameters_on_a_tie() -> None:
    clear = choose_model({"kannala_brandt": _held(0.5), "fisheye624": _held(0.1), "double_sphere": _held(math.inf)})
    assert clear.model == "fisheye624"
    assert "held-out p90 0.1 px" in clear.reason and "vs kannala_brandt 0.5, double_sphere inf" in clear.reason
    tie = choose_model({"fisheye624": _held(0.10), "kannala_brandt": _held(0.12)})  # within 0.05 px + 5%
    assert tie.model == "kannala_brandt"
    assert "ties fisheye624 (0.1 px, 16 parameters) within 0.05 px + 5%: fewer parameters (8)" in tie.reason
    assert choose_model({"pinhole": _held(math.nan), "kannala_brandt": _held(2.0)}).model == "kannala_brandt"
    with pytest.raises(ValueError, match="at least one"):
        choose_model({})


def test_calibrate_camera_keeps_the_simplest_exact_family_and_skips_hopeless_ones() -> None:
    points, pixels, depths, frame = _frames(num_frames=10, per_frame=20, seed=1)
    folds = _point_folds(frame, 10, 3)
    assert set(fittable_models()) == {"pinhole", "kannala_brandt", "fisheye624", "double_sphere"}
    lines: list[str] = []
    cal = calibrate_camera(points, pixels, depths, folds, W, H, ["pinhole", "kannala_brandt", "fisheye624"],
                           progress=lines.append)
    # Kannala-Brandt data: FISHEYE624 is as exact on the held-out frames, with twice the parameters.
    assert cal.choice.model == cal.fit.model == "kannala_brandt"
    assert "ties fisheye624" in cal.choice.reason and "fewer parameters (8)" in cal.choice.reason
    assert cal.heldout.p90_px < 1e-3 and cal.candidates["fisheye624"].heldout.p90_px < 1e-3
    # A pinhole cannot see 78 degrees off axis: its training error alone rules it out, its folds are skipped.
    pin = cal.candidates["pinhole"]
    assert pin.heldout is None and "held-out not measured" in pin.skipped and pin.formula_p90_px > 1.0
    assert "pinhole" in cal.choice.reason and any("pinhole: held-out not measured" in line for line in lines)
    one = calibrate_camera(points, pixels, depths, folds, W, H, ["kannala_brandt"])
    assert one.choice is None and one.fit.model == "kannala_brandt"
    with pytest.raises(ValueError, match="at least one camera model"):
        calibrate_camera(points, pixels, depths, folds, W, H, [])


def test_sequences_must_share_one_rig() -> None:
    """One depth plane explains sequences of one rig; a camera turned by 2 degrees in one sequence is named."""
    seqs = [_frames(num_frames=5, seed=s) for s in (2, 3)]
    plane = depth_plane(seqs[0][0], seqs[0][2])
    assert plane.rms_m < 1e-9 and abs(float(plane.axis.norm()) - 1.0) < 1e-9  # the optical axis, a unit vector
    check_shared_rig("cam0", ["a", "b"], [s[0] for s in seqs], [s[2] for s in seqs])
    axis = HEADSET_FROM_CAMERA[:3, 2]  # the optical axis in the headset frame; turn it about a perpendicular
    perp = torch.linalg.cross(axis, torch.tensor([1.0, 0.0, 0.0], dtype=F64))
    turn = make_transform(axis_angle_to_matrix(perp / perp.norm() * math.radians(2.0)), torch.zeros(3, dtype=F64))
    other = _frames(num_frames=5, seed=4, pose=turn @ HEADSET_FROM_CAMERA)
    with pytest.raises(ValueError, match=r"cam0: the sequences do not share one rig: c's optical axis .* is 2\.00 deg"):
        check_shared_rig("cam0", ["a", "b", "c"], [s[0] for s in seqs + [other]], [s[2] for s in seqs + [other]])
    # Depth noise of 1 mm is not a different rig.
    g = torch.Generator().manual_seed(5)
    noisy = [s[2] + 1e-3 * torch.randn(s[2].shape, generator=g, dtype=F64) for s in seqs]
    check_shared_rig("cam0", ["a", "b"], [s[0] for s in seqs], noisy)
