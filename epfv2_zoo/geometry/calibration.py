"""Fitting a camera's intrinsics and ``headset_from_camera`` to 3D-2D correspondences.

Inputs: ``points_headset (N, 3)`` in metres (headset frame: x left, y up, z forward), their observed
``pixels (N, 2)`` (pixel centres at integers, :mod:`epfv2_zoo.geometry.cameras.base`), the image size, and
optionally each point's camera-frame depth ``depths (N,)`` in metres (EgoBody3M ships it). Works for any
registered camera model with ``fx, fy, cx, cy`` through :func:`get_camera_model`.

Method (all in float64):

1. Points behind the camera never enter: with ``depths``, only ``depth > 0``; without, a point counts only
   while the current estimate puts it in front (``z > 0``) and inside the model's valid domain.
2. Initialisation over a grid of intrinsics (:mod:`~epfv2_zoo.geometry.calibration_init`): principal point at the
   image centre, focal ``f = focal_grid * max(W, H)``, shape parameters (``xi``, ``alpha`` ...) from
   :attr:`FitConfig.shape_grid`, everything else 0, each candidate's pose in closed form (Kabsch with depths, a DLT on
   the rays without), candidates ranked by median reprojection error.
3. Starts: the best candidate of each shape setting, the ``num_starts`` best of those, topped up with the next-best
   candidates when the model has fewer shape settings (Kannala-Brandt and FISHEYE624 have one). Each is refined by
   a bounded Levenberg-Marquardt on a robust loss (:mod:`~epfv2_zoo.geometry.calibration_solver`) over intrinsics,
   rotation vector and translation, projecting with the model's widest domain (its formula past a fold, so a point
   there keeps pulling the coefficients). The lowest robust cost wins and is refined once more on the points within
   ``trim_factor`` x its median error. Every start's result is kept in the report: a start whose projections differ
   from the winner's by more than ``start_agreement_px`` ended in another minimum, and the report says so.
4. The report uses the model's own domain, as a rig does: median / 90th-percentile reprojection error (px) over the
   points the fitted camera projects; points it cannot (past the angle where its polynomial folds back) are counted
   as ``num_outside`` with their angles and the formula's error there (the measured reason). Inliers are the points
   it projects within ``inlier_threshold_px``. Double Sphere's fx, xi and alpha are strongly coupled when the points
   cover less than a hemisphere: compare fits by their projections, not by their parameters.

The fit runs torch on one thread (restored afterwards): the problems are tiny (a few hundred points, ~20 unknowns).
Held-out errors and model choice: :mod:`~epfv2_zoo.geometry.calibration_heldout`.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from epfv2_zoo.geometry.calibration_init import INVALID_ERROR_PX, initial_intrinsics, initial_poses
from epfv2_zoo.geometry.calibration_solver import Problem
from epfv2_zoo.geometry.cameras import CameraModel, get_camera_model, in_image
from epfv2_zoo.geometry.rig import CameraSpec
from epfv2_zoo.geometry.transforms import apply_transform, invert_transform, make_transform

Tensor = torch.Tensor
F64 = torch.float64

#: Default grids for shape parameters, by parameter name; any other parameter starts at 0.
DEFAULT_SHAPE_GRID: tuple[tuple[str, tuple[float, ...]], ...] = (
    ("xi", (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0)),
    ("alpha", (0.0, 0.2, 0.4, 0.5, 0.6, 0.8)),
)
#: Bounds used in the refinement, by parameter name (others are free; fx, fy > 1 px always).
DEFAULT_BOUNDS: tuple[tuple[str, float, float], ...] = (("alpha", 0.0, 1.0), ("xi", -1.0, 10.0))


@dataclass(frozen=True)
class FitConfig:
    """Settings of :func:`fit_camera` (see the module docstring for the method)."""

    #: Focal candidates as multiples of ``max(width, height)``.
    focal_grid: tuple[float, ...] = tuple(float(f) for f in np.geomspace(0.15, 5.0, 24))
    shape_grid: tuple[tuple[str, tuple[float, ...]], ...] = DEFAULT_SHAPE_GRID
    bounds: tuple[tuple[str, float, float], ...] = DEFAULT_BOUNDS
    #: How many initial candidates are refined.
    num_starts: int = 4
    #: Robust loss (scipy's definitions): "soft_l1", "huber", "cauchy" or "linear".
    loss: str = "soft_l1"
    #: Residual scale (px) where the robust loss starts to flatten.
    loss_scale_px: float = 3.0
    #: Weight of the depth residual (px per metre) when depths are given.
    depth_weight_px_per_m: float = 1000.0
    #: Final refinement on points with error below ``trim_factor`` x median (0 disables it).
    trim_factor: float = 3.0
    #: A point is an inlier when its reprojection error is below this (px).
    inlier_threshold_px: float = 10.0
    #: Levenberg-Marquardt iterations per refinement.
    max_iterations: int = 100
    #: Two starts agree when their projections of every point differ by at most this (px).
    start_agreement_px: float = 0.5
    #: A refinement whose RMS residual (px) is below this and improves by less than 0.1 % of it in an iteration has
    #: converged (0 disables it). Near-exact labels (EgoBody3M's) are crept towards at a few % per iteration along
    #: valleys where the projections no longer change; ``epfv2 calibrate`` sets 0.01 px (FISHEYE624 leaves a median
    #: 0.001 px on EgoBody3M's labels).
    exact_rms_px: float = 0.0


@dataclass(frozen=True)
class StartResult:
    """One refined start: its initial and final median error (px, every point, the objective's widest domain), robust
    cost, and the largest difference (px) between its projections and the winner's over the points."""

    initial_median_px: float
    final_median_px: float
    cost: float
    max_diff_px: float

    def agrees(self, tolerance_px: float) -> bool:
        return self.max_diff_px <= tolerance_px


@dataclass(frozen=True)
class Residuals:
    """Per point of ``N`` correspondences under a fitted camera.

    ``pixels``, ``projected`` ``(N, 2)`` px; ``inside (N,)`` bool, whether the camera projects the point (the model's
    own domain, as a rig projects); ``errors (N,)`` px, ``|projected - pixels|``; ``angles_deg (N,)`` the angle to the
    optical axis. Where a point is not ``inside``, ``projected`` and ``errors`` are the model's formula past its fold
    (``INVALID_ERROR_PX`` where even that has no value): statistics of the camera's error use ``errors[inside]``.
    """

    pixels: Tensor
    projected: Tensor
    inside: Tensor
    errors: Tensor
    angles_deg: Tensor


def error_stats(errors: Tensor) -> tuple[float, float, float]:
    """``(median, 90th percentile, mean)`` of ``errors (N,)`` px; NaN for an empty set."""
    if errors.numel() == 0:
        return math.nan, math.nan, math.nan
    return float(errors.median()), float(torch.quantile(errors, 0.9)), float(errors.mean())


@dataclass(frozen=True)
class FitReport:
    """Quality of a fit over the ``num_points`` correspondences in front of the camera (module docstring, step 4)."""

    model: str
    #: Median / 90th percentile / mean error (px) over the ``num_inside`` points the fitted camera projects.
    median_px: float
    p90_px: float
    mean_px: float
    num_points: int
    num_inside: int
    num_inliers: int
    inlier_threshold_px: float
    #: Which start (0 = best initial candidate) gave the final fit, and every start's result.
    best_start: int
    starts: tuple[StartResult, ...]
    start_agreement_px: float
    #: The widest angle (deg) of a point inside; the angles (min, max) of those outside, and the formula's median error
    #: there (px; small: the labels follow the model's polynomial past its fold), None when every point is inside.
    inside_max_angle_deg: float
    outside_angles_deg: tuple[float, float] | None
    outside_formula_median_px: float | None
    #: How many of the points outside have their label on the sensor (a dataset that marks them visible has training
    #: targets there that this camera cannot reproduce).
    outside_on_sensor: int = 0

    @property
    def num_starts(self) -> int:
        return len(self.starts)

    @property
    def num_outside(self) -> int:
        return self.num_points - self.num_inside

    @property
    def starts_agree(self) -> bool:
        """Whether every start ended at the winner's projections (no other local minimum was found)."""
        return all(s.agrees(self.start_agreement_px) for s in self.starts)


@dataclass(frozen=True)
class CameraFit:
    """A fitted camera: ``params (P,)`` in the model's order and ``headset_from_camera (4, 4)`` (m), float64."""

    model: str
    params: Tensor
    headset_from_camera: Tensor
    width: int
    height: int
    report: FitReport

    def to_camera_spec(self, name: str) -> CameraSpec:
        """The :class:`~epfv2_zoo.geometry.rig.CameraSpec` (rig entry) of this fit, named ``name``."""
        return CameraSpec(name=name, model=self.model, params=self.params.tolist(), width=self.width,
                          height=self.height, headset_from_camera=self.headset_from_camera.tolist())

    def residuals(self, points_headset: Tensor, pixels: Tensor) -> Residuals:
        """:class:`Residuals` of correspondences ``points_headset (N, 3)`` m, ``pixels (N, 2)`` px (e.g. held out)."""
        cam = apply_transform(invert_transform(self.headset_from_camera), points_headset.to(F64))
        return residuals(get_camera_model(self.model), self.params, cam, pixels.to(F64))


def residuals(cls: type[CameraModel], params: Tensor, points_cam: Tensor, pixels: Tensor) -> Residuals:
    """:class:`Residuals` of camera-frame points ``(N, 3)`` and their ``pixels (N, 2)`` under ``params (P,)``.

    Outside the model's domain, ``projected`` / ``errors`` are the model's formula (its widest domain), or
    ``INVALID_ERROR_PX`` away where even that has no value.
    """
    uv, inside = cls.project(params, points_cam)
    domain = cls.widest_domain(params)
    raw, raw_ok = (uv, inside) if domain is None else cls.project(params, points_cam, domain=domain)
    err = (raw - pixels).norm(dim=-1)
    return Residuals(pixels=pixels, projected=raw, inside=inside,
                     errors=torch.where(raw_ok, err, torch.full_like(err, INVALID_ERROR_PX)),
                     angles_deg=torch.rad2deg(torch.atan2(points_cam[:, :2].norm(dim=-1), points_cam[:, 2])))


def _as_f64(name: str, x, shape_tail: tuple[int, ...]) -> Tensor:
    t = torch.as_tensor(x).detach().to(dtype=F64, device="cpu")
    if t.dim() != 1 + len(shape_tail) or tuple(t.shape[1:]) != shape_tail:
        raise ValueError(f"{name} must have shape (N, {', '.join(map(str, shape_tail))}), got {tuple(t.shape)}"
                         if shape_tail else f"{name} must have shape (N,), got {tuple(t.shape)}")
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains non-finite values")
    return t


@contextlib.contextmanager
def _single_thread() -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def fit_camera(
    points_headset: Tensor | np.ndarray,
    pixels: Tensor | np.ndarray,
    width: int,
    height: int,
    model: str = "double_sphere",
    depths: Tensor | np.ndarray | None = None,
    config: FitConfig | None = None,
    progress: Callable[[str], None] | None = None,
) -> CameraFit:
    """Fit ``model``'s intrinsics and ``headset_from_camera`` to correspondences (module docstring).

    ``points_headset (N, 3)`` m (headset frame), ``pixels (N, 2)`` px, image ``width x height`` px, optional
    camera-frame ``depths (N,)`` m (points with depth <= 0 are dropped). ``progress`` receives one line per
    refined start. Returns a :class:`CameraFit` (``.to_camera_spec(name)`` gives the rig entry, ``.report``
    the reprojection errors). Raises ``ValueError`` on bad shapes, non-finite input or too few points.
    """
    with _single_thread():
        return _fit_camera(points_headset, pixels, width, height, model, depths, config or FitConfig(), progress)


def _choose_starts(groups: Tensor, score: Tensor, num_starts: int) -> list[int]:
    """The best candidate per shape setting, the ``num_starts`` best of those, then the next-best candidates."""
    best_per_group = [int(torch.nonzero(groups == g).squeeze(-1)[score[groups == g].argmin()])
                      for g in groups.unique().tolist()]
    best_per_group.sort(key=lambda i: float(score[i]))
    starts = best_per_group[: max(1, num_starts)]
    for i in torch.argsort(score, stable=True).tolist():
        if len(starts) >= num_starts:
            break
        if i not in starts and math.isfinite(float(score[i])):
            starts.append(i)
    return starts


def _fit_camera(points_headset, pixels, width, height, model, depths, config: FitConfig, progress) -> CameraFit:
    cls = get_camera_model(model)
    if not {"fx", "fy", "cx", "cy"} <= set(cls.param_names):
        raise ValueError(f"fit_camera needs a model with fx, fy, cx, cy parameters; {model!r} has {cls.param_names}")
    points = _as_f64("points_headset", points_headset, (3,))
    pixels_t = _as_f64("pixels", pixels, (2,))
    if points.shape[0] != pixels_t.shape[0]:
        raise ValueError(f"points_headset and pixels differ in length: {points.shape[0]} vs {pixels_t.shape[0]}")
    depth_t = None
    if depths is not None:
        depth_t = _as_f64("depths", depths, ())
        if depth_t.shape[0] != points.shape[0]:
            raise ValueError(f"depths has {depth_t.shape[0]} entries for {points.shape[0]} points")
        front = depth_t > 0
        points, pixels_t, depth_t = points[front], pixels_t[front], depth_t[front]
    if points.shape[0] < 8:
        raise ValueError(f"fit_camera needs at least 8 correspondences in front of the camera, got {points.shape[0]}")
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")

    candidates, groups = initial_intrinsics(cls, width, height, config.focal_grid, config.shape_grid)
    rot, t, score = initial_poses(cls, candidates, points, pixels_t, depth_t)
    starts = _choose_starts(groups, score, config.num_starts)

    problem = Problem(cls, points, pixels_t, depth_t, config)
    everything = np.ones(points.shape[0], dtype=bool)
    refined = []
    for k, i in enumerate(starts):
        x0 = np.concatenate([candidates[i].numpy(), Rotation.from_matrix(rot[i].numpy()).as_rotvec(), t[i].numpy()])
        x, cost = problem.solve(x0, everything)
        med = float(problem.errors(x)[0].median())
        refined.append((x, cost, float(score[i]), med))
        if progress is not None:
            progress(f"{model}: start {k + 1}/{len(starts)}: initial median {float(score[i]):.2f} px -> "
                     f"{med:.2f} px")
    best_start = min(range(len(refined)), key=lambda k: refined[k][1])
    x = refined[best_start][0]
    if config.trim_factor > 0:
        err = problem.errors(x)[0]
        keep = (err <= config.trim_factor * max(float(err.median()), config.loss_scale_px / 3)).numpy()
        if keep.sum() >= 8:
            x = problem.solve(x, keep)[0]

    params, rotation, translation = problem.split(x)
    cls.validate_params(params)
    headset_from_camera = invert_transform(make_transform(rotation, translation))
    report = _report(cls, problem, x, refined, best_start, config, width, height)
    return CameraFit(model=model, params=params, headset_from_camera=headset_from_camera, width=int(width),
                     height=int(height), report=report)


def _report(cls, problem: Problem, x: np.ndarray, refined: list, best_start: int, config: FitConfig, width: int,
            height: int) -> FitReport:
    """The :class:`FitReport` of the final ``x`` and the refined starts ``(x, cost, initial median, final median)``
    for a ``width x height`` px image."""
    params, rotation, translation = problem.split(x)
    cam = problem.points @ rotation.T + translation
    # Without depths, the points that entered are those the fit puts in front.
    entered = torch.ones(cam.shape[0], dtype=torch.bool) if problem.depths is not None else cam[:, 2] > 0
    res = residuals(cls, params, cam[entered], problem.pixels[entered])
    inside, outside = res.inside, ~res.inside
    median, p90, mean = error_stats(res.errors[inside])
    winner = _projections(problem, refined[best_start][0])  # before the trimmed refinement, as the other starts
    starts = tuple(StartResult(initial_median_px=s0, final_median_px=s1, cost=float(c),
                               max_diff_px=_max_difference(winner, _projections(problem, xs)))
                   for xs, c, s0, s1 in refined)
    return FitReport(
        model=cls.name, median_px=median, p90_px=p90, mean_px=mean, num_points=int(inside.numel()),
        num_inside=int(inside.sum()), num_inliers=int((inside & (res.errors < config.inlier_threshold_px)).sum()),
        inlier_threshold_px=config.inlier_threshold_px, best_start=best_start, starts=starts,
        start_agreement_px=config.start_agreement_px,
        inside_max_angle_deg=float(res.angles_deg[inside].max()) if inside.any() else math.nan,
        outside_angles_deg=((float(res.angles_deg[outside].min()), float(res.angles_deg[outside].max()))
                            if outside.any() else None),
        outside_formula_median_px=float(res.errors[outside].median()) if outside.any() else None,
        outside_on_sensor=int((outside & in_image(res.pixels, width, height)).sum()),
    )


def _projections(problem: Problem, x: np.ndarray) -> tuple[Tensor, Tensor]:
    """Pixels ``(N, 2)`` and validity ``(N,)`` of every point under ``x`` (the model's own domain)."""
    params, rotation, translation = problem.split(x)
    return problem.cls.project(params, problem.points @ rotation.T + translation)


def _max_difference(a: tuple[Tensor, Tensor], b: tuple[Tensor, Tensor]) -> float:
    """Largest pixel difference between two projections of the same points; inf where only one projects a point."""
    if not torch.equal(a[1], b[1]):
        return math.inf
    both = a[1] & b[1]
    return float((a[0] - b[0])[both].norm(dim=-1).max()) if both.any() else 0.0
