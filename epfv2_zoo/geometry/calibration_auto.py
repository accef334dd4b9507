"""One camera's calibration in one or several camera-model families, each with held-out errors, and the choice.

:func:`calibrate_camera` fits every family asked for on all points (the rig's candidate) and cross-validates it
(:mod:`~epfv2_zoo.geometry.calibration_heldout`), then keeps the best held-out family (:func:`choose_model`). A family
whose *training* 90th-percentile error already exceeds ``PRUNE_FACTOR`` x the best held-out one (plus the tie band)
is taken not to win (a fit's error on frames it did not see is rarely below its error on the frames it saw; the
factor leaves room) and its folds are skipped, said so in its :class:`Candidate`. The families are tried in the
order of their training errors.

Points ``(N, 3)`` headset frame (m), pixels px, depths camera frame (m).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from epfv2_zoo.geometry.calibration import CameraFit, FitConfig, error_stats, fit_camera
from epfv2_zoo.geometry.calibration_heldout import TIE_PX, Choice, HeldOut, choose_model, cross_validate
from epfv2_zoo.geometry.cameras import CAMERA_MODELS

Tensor = torch.Tensor
#: A family is cross-validated unless its training p90 exceeds PRUNE_FACTOR x the best held-out p90 + TIE_PX.
PRUNE_FACTOR = 2.0


def fittable_models() -> list[str]:
    """Registered camera models :func:`fit_camera` can fit (those with ``fx, fy, cx, cy``), by parameter count."""
    names = [n for n, cls in CAMERA_MODELS.items() if {"fx", "fy", "cx", "cy"} <= set(cls.param_names)]
    return sorted(names, key=lambda n: (CAMERA_MODELS[n].num_params(), n))


@dataclass(frozen=True)
class Candidate:
    """One family's fit on all points, its training p90 over every point (the formula past a fold too; px), and
    its held-out errors, or None with the reason its folds were skipped."""

    fit: CameraFit
    formula_p90_px: float
    heldout: HeldOut | None
    skipped: str | None = None


@dataclass(frozen=True)
class CameraCalibration:
    """The chosen family's fit and held-out errors, every candidate, and the choice (None: one family asked)."""

    fit: CameraFit
    heldout: HeldOut
    candidates: dict[str, Candidate]
    choice: Choice | None


def calibrate_camera(points: Tensor, pixels: Tensor, depths: Tensor | None, folds: Tensor, width: int, height: int,
                     models: Sequence[str], config: FitConfig | None = None,
                     progress: Callable[[str], None] | None = None) -> CameraCalibration:
    """Fit ``models`` (module docstring) to one camera's correspondences; ``folds (N,)`` each point's fold."""
    if not models:
        raise ValueError("calibrate_camera needs at least one camera model")
    say = progress or (lambda line: None)
    fits = {}
    for model in models:
        fit = fit_camera(points, pixels, width, height, model=model, depths=depths, config=config, progress=progress)
        res = fit.residuals(points, pixels)
        fits[model] = (fit, error_stats(res.errors)[1])
    candidates: dict[str, Candidate] = {}
    best_heldout = None
    for model in sorted(fits, key=lambda m: fits[m][1]):
        fit, p90 = fits[model]
        if best_heldout is not None and p90 > PRUNE_FACTOR * best_heldout + TIE_PX:
            why = (f"held-out not measured: its training p90 {p90:.3g} px exceeds {PRUNE_FACTOR:g} x the best held-out "
                   f"p90 ({best_heldout:.3g} px) + {TIE_PX} px")
            say(f"{model}: {why}")
            candidates[model] = Candidate(fit, p90, None, why)
            continue
        heldout = cross_validate(points, pixels, depths, folds, width, height, model, config, progress)
        candidates[model] = Candidate(fit, p90, heldout)
        best_heldout = min(heldout.formula_p90_px, best_heldout if best_heldout is not None else float("inf"))
    measured = {m: c.heldout for m, c in candidates.items() if c.heldout is not None}
    choice = choose_model(measured) if len(models) > 1 else None
    skipped = [f"{m} {c.formula_p90_px:.3g}" for m, c in candidates.items() if c.heldout is None]
    if choice is not None and skipped:
        choice = Choice(choice.model, f"{choice.reason}; training p90 already above {PRUNE_FACTOR:g} x that + "
                                      f"{TIE_PX} px (not cross-validated): {', '.join(skipped)}")
    chosen = choice.model if choice is not None else models[0]
    return CameraCalibration(fit=candidates[chosen].fit, heldout=candidates[chosen].heldout, candidates=candidates,
                             choice=choice)
