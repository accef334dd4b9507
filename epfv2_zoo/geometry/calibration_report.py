"""The fit report written next to a calibrated rig (``<rig>.report.json``) and its printed table.

Per camera: the chosen ``model``; ``median_px`` / ``p90_px`` (the fit's error on the points it was fitted to) beside
``heldout_median_px`` / ``heldout_p90_px`` (k-fold over frames, :mod:`~epfv2_zoo.geometry.calibration_heldout`), both
over the points the camera projects; ``points`` (correspondences in front of the camera), ``inside`` (those it
projects), ``inliers`` (projected within the inlier threshold); ``outside`` with the measured reason when some points
lie past the field's edge; the optimiser's ``starts`` and whether they agree; per-sequence medians; with
``--camera-model auto`` every family's held-out errors and why the chosen one won. Pixels are px; non-finite numbers
are written as null (JSON has no inf).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from epfv2_zoo.geometry.calibration import CameraFit, error_stats
from epfv2_zoo.geometry.calibration_auto import Candidate, CameraCalibration
from epfv2_zoo.geometry.calibration_heldout import HeldOut
from epfv2_zoo.geometry.cameras import get_camera_model


@dataclass(frozen=True)
class CameraResult:
    """What the report says about one camera: its calibration (:mod:`~epfv2_zoo.geometry.calibration_auto`), the
    fit's median error (px) over each sequence's points by sequence name, and the residual picture's file name."""

    name: str
    calibration: CameraCalibration
    per_sequence_median_px: dict[str, float] = field(default_factory=dict)
    residual_plot: str | None = None

    @property
    def fit(self) -> CameraFit:
        return self.calibration.fit

    @property
    def heldout(self) -> HeldOut:
        return self.calibration.heldout


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def outside_reason(result: CameraResult) -> str | None:
    """One sentence on the points past the field's edge (counts, angles, the formula's error there), or None."""
    r = result.fit.report
    if r.outside_angles_deg is None:
        return None
    lo, hi = r.outside_angles_deg
    return (f"{r.num_outside} of {r.num_points} points lie {lo:.1f}-{hi:.1f} deg off the optical axis, past the angle "
            f"where the fitted {r.model} polynomial folds back (inside: up to {r.inside_max_angle_deg:.1f} deg); "
            f"the formula evaluated past its fold reproduces their labels to a median {r.outside_formula_median_px:.3g}"
            f" px, so the labels follow the polynomial beyond the lens field, where no ray projects "
            f"({r.outside_on_sensor} of those labels are on the sensor)")


def starts_note(result: CameraResult) -> str:
    """Whether the optimiser's starts agree, in one line."""
    r = result.fit.report
    agree = [s.agrees(r.start_agreement_px) for s in r.starts]
    if all(agree):
        return f"all {r.num_starts} starts reached the same projections (within {r.start_agreement_px} px)"
    others = [s.final_median_px for s, ok in zip(r.starts, agree) if not ok]
    medians = ", ".join(f"{m:.3g}" for m in others)
    return (f"{len(others)} of {r.num_starts} starts ended in other minima (median {medians} px); kept start "
            f"{r.best_start + 1} (lowest robust cost); {sum(agree)} start(s) reached it")


def camera_dict(result: CameraResult) -> dict[str, Any]:
    """The report entry of one camera (module docstring)."""
    r, h = result.fit.report, result.heldout
    out: dict[str, Any] = {
        "model": r.model,
        "parameters": get_camera_model(r.model).num_params(),
        "median_px": _finite(r.median_px), "p90_px": _finite(r.p90_px),
        "heldout_median_px": _finite(h.median_px), "heldout_p90_px": _finite(h.p90_px),
        "heldout_folds": h.num_folds, "heldout_inside": h.num_inside,
        "inliers": r.num_inliers, "inlier_threshold_px": r.inlier_threshold_px,
        "points": r.num_points, "inside": r.num_inside,
        "outside": None if r.outside_angles_deg is None else {
            "points": r.num_outside, "angles_deg": list(r.outside_angles_deg),
            "inside_max_angle_deg": r.inside_max_angle_deg, "on_sensor": r.outside_on_sensor,
            "formula_median_px": _finite(r.outside_formula_median_px), "reason": outside_reason(result)},
        "starts": {
            "agree": r.starts_agree, "best": r.best_start, "agreement_px": r.start_agreement_px,
            "note": starts_note(result),
            "results": [{"initial_median_px": _finite(s.initial_median_px),
                         "final_median_px": _finite(s.final_median_px), "max_diff_px": _finite(s.max_diff_px)}
                        for s in r.starts]},
        "per_sequence_median_px": {k: _finite(v) for k, v in result.per_sequence_median_px.items()},
        "residual_plot": result.residual_plot,
    }
    cal = result.calibration
    if cal.choice is not None:
        out["choice"] = cal.choice.reason
        out["candidates"] = {m: _candidate_dict(c) for m, c in cal.candidates.items()}
    return out


def _candidate_dict(c: Candidate) -> dict[str, Any]:
    r, h = c.fit.report, c.heldout
    out = {"parameters": get_camera_model(r.model).num_params(), "median_px": _finite(r.median_px),
           "p90_px": _finite(r.p90_px), "formula_p90_px": _finite(c.formula_p90_px), "inside": r.num_inside}
    if h is None:
        out["heldout"] = c.skipped
    else:
        out.update(heldout_median_px=_finite(h.median_px), heldout_p90_px=_finite(h.p90_px),
                   heldout_formula_p90_px=_finite(h.formula_p90_px), heldout_inside=h.num_inside)
    return out


def report_path(rig_path: str | Path) -> Path:
    """``<rig>.report.json`` beside the rig file (``rig.json`` -> ``rig.report.json``)."""
    rig_path = Path(rig_path)
    return rig_path.with_name(rig_path.stem + ".report.json")


def write_report(path: str | Path, header: dict[str, Any], results: list[CameraResult]) -> None:
    """Write ``header`` (rig file, sequences, folds, ...) and every camera's entry as indented JSON."""
    data = dict(header, cameras={r.name: camera_dict(r) for r in results})
    Path(path).write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")


def table(results: list[CameraResult]) -> str:
    """The printed summary: one row per camera, training and held-out error side by side."""
    head = (f"{'camera':<8}{'model':<16}{'points':>7}{'inside':>7}{'inliers':>8}{'median px':>11}{'p90 px':>9}"
            f"{'held-out median':>17}{'held-out p90':>14}")
    rows = [head]
    for res in results:
        r, h = res.fit.report, res.heldout
        rows.append(f"{res.name:<8}{r.model:<16}{r.num_points:>7}{r.num_inside:>7}{r.num_inliers:>8}"
                    f"{r.median_px:>11.4f}{r.p90_px:>9.4f}{h.median_px:>17.4f}{h.p90_px:>14.4f}")
    return "\n".join(rows)


def per_sequence_medians(fit: CameraFit, sequences: dict[str, tuple]) -> dict[str, float]:
    """Median error (px) of ``fit`` over each sequence's ``(points (N, 3), pixels (N, 2))``, the points it projects
    (a sequence far above the others was recorded with another rig, or has bad labels)."""
    out = {}
    for name, (points, pixels) in sequences.items():
        res = fit.residuals(points, pixels)
        out[name] = error_stats(res.errors[res.inside])[0]
    return out
