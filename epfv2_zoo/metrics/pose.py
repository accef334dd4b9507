"""torchmetrics ``Metric`` classes for 3D pose accuracy: MPJPE, MPJVE, PA-MPJPE, per-part MPJPE, PCK3D.

Conventions:

* ``update(pred, target, joint_valid=None, frame_valid=None)`` with ``pred``/``target (B, T, J, 3)``
  in metres, ``joint_valid (B, T, J)`` and ``frame_valid (B, T)`` bool (see
  ``epfv2_zoo.metrics.functional`` for the definitions). Inputs are cast to float64 before the sums.
* States are SUMS (float64) and COUNTS (int64) with ``dist_reduce_fx="sum"``: under DDP, compute()
  gives the single-process result on the union of the shards, up to float64 summation order.
* ``units``: ``"cm"`` (EgoBody3M benchmarks), ``"mm"`` (Ego4View) or ``"m"``; applied at compute()
  only. MPJVE is in units per frame. PCK3D / AUC are fractions in [0, 1] (thresholds in metres).
* compute() with nothing valid seen raises ValueError (the metric is undefined), so an all-masked
  batch contributes nothing to update() but ``metric(batch)`` (forward) on such a batch raises;
  prefer ``update`` + ``compute`` for evaluation loops where whole batches can be masked.
* MPJVE pairs consecutive frames inside each clip of one update call, never across calls.
"""

from __future__ import annotations

from typing import Any, Callable, Literal

import torch
from torchmetrics import Metric

from epfv2_zoo.body.skeleton import EGOBODY3M_SKELETON
import epfv2_zoo.metrics.functional as F

Tensor = torch.Tensor
Units = Literal["m", "cm", "mm"]

#: Metres -> reported unit.
UNIT_SCALE: dict[str, float] = {"m": 1.0, "cm": 100.0, "mm": 1000.0}

#: EgoBody3M per-part groups (26-joint Momentum rig), the skeleton's own data. An inference of the zoo: the EgoBody3M
#: and EPFv2 papers name the parts (wrists, shoulders, legs, feet) but publish no joint lists;
#: see ../shared/reference/datasets.md.
EGOBODY3M_PART_GROUPS: dict[str, tuple[int, ...]] = dict(EGOBODY3M_SKELETON.part_groups)


def unit_scale(units: str) -> float:
    """Factor from metres to ``units`` ("m", "cm", "mm"); ValueError otherwise."""
    if units not in UNIT_SCALE:
        raise ValueError(f"units must be one of {sorted(UNIT_SCALE)}, got {units!r}")
    return UNIT_SCALE[units]


def as_float64(*tensors: Tensor | None) -> tuple[Tensor | None, ...]:
    """Floating tensors cast to float64 (others, masks included, unchanged)."""
    return tuple(t.to(torch.float64) if t is not None and t.is_floating_point() else t for t in tensors)


def accumulate(metric: Metric, **terms: Tensor) -> None:
    """Add each term to the metric state of the same name (moved to the state's device)."""
    for name, value in terms.items():
        state = getattr(metric, name)
        setattr(metric, name, state + value.to(state.device))


class _SumCountMetric(Metric):
    """A length-error metric ``sum / count`` in ``units``; subclasses set ``_terms`` and ``_name``."""

    is_differentiable = False
    higher_is_better = False
    full_state_update = False
    _name = "metric"
    _terms: Callable[..., tuple[Tensor, Tensor]]

    def __init__(self, units: Units = "cm", **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.units = units
        self._scale = unit_scale(units)
        self.add_state("total", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", default=torch.tensor(0, dtype=torch.int64), dist_reduce_fx="sum")

    def update(self, pred: Tensor, target: Tensor, joint_valid: Tensor | None = None,
               frame_valid: Tensor | None = None) -> None:
        """Accumulate one batch: ``pred``/``target (B, T, J, 3)`` m, masks ``(B, T, J)`` / ``(B, T)`` bool."""
        total, count = self._terms(*as_float64(pred, target), joint_valid, frame_valid)
        accumulate(self, total=total, count=count)

    def compute(self) -> Tensor:
        """The metric in ``units`` (float64 scalar); ValueError when no valid joint was seen."""
        return F.ratio(self.total, self.count, self._name) * self._scale


class MPJPE(_SumCountMetric):
    """Mean per-joint position error in ``units`` over valid joints and frames."""

    _name = "MPJPE"
    _terms = staticmethod(F.mpjpe_sum_count)


class MPJVE(_SumCountMetric):
    """Mean per-joint velocity error in ``units`` per frame over valid consecutive pairs."""

    _name = "MPJVE"
    _terms = staticmethod(F.mpjve_sum_count)


class PAMPJPE(_SumCountMetric):
    """MPJPE after per-frame similarity Procrustes alignment (no reflections), in ``units``."""

    _name = "PA-MPJPE"
    _terms = staticmethod(F.pa_mpjpe_sum_count)


class PerPartMPJPE(Metric):
    """MPJPE per named joint group, in ``units``; compute() returns ``{group name: value}``.

    Args:
        groups: ``{name: joint indices}`` or ``(name, indices)`` pairs (e.g. ``EGOBODY3M_PART_GROUPS``).
        units: "cm", "mm" or "m".
    """

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    def __init__(self, groups: F.PartGroups, units: Units = "cm", **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.groups = F.normalize_part_groups(groups)
        if not self.groups:
            raise ValueError("PerPartMPJPE needs at least one part group")
        self.units = units
        self._scale = unit_scale(units)
        n = len(self.groups)
        self.add_state("totals", default=torch.zeros(n, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("counts", default=torch.zeros(n, dtype=torch.int64), dist_reduce_fx="sum")

    def update(self, pred: Tensor, target: Tensor, joint_valid: Tensor | None = None,
               frame_valid: Tensor | None = None) -> None:
        """Accumulate one batch: ``pred``/``target (B, T, J, 3)`` m, masks ``(B, T, J)`` / ``(B, T)`` bool."""
        totals, counts = F.per_part_sum_count(*as_float64(pred, target), self.groups, joint_valid, frame_valid)
        accumulate(self, totals=totals, counts=counts)

    def compute(self) -> dict[str, Tensor]:
        """``{group name: MPJPE in units}``; ValueError naming a group that never had a valid joint."""
        return {name: F.ratio(self.totals[i], self.counts[i], f"MPJPE of part {name!r}") * self._scale
                for i, name in enumerate(self.groups)}


class PCK3D(Metric):
    """PCK3D at ``threshold`` metres and its AUC over ``auc_steps`` thresholds in [0, ``auc_max``] m.

    compute() returns ``{"pck3d": fraction, "auc": mean PCK over the AUC thresholds}`` (both in [0, 1]).
    Defaults: 0.150 m and 0 .. 0.150 m in 31 steps (0, 5, ..., 150 mm), the MPI-INF-3DHP convention
    used by Ego4View / EgoPoseFormer; PCK counts errors strictly below the threshold.
    """

    is_differentiable = False
    higher_is_better = True
    full_state_update = False

    def __init__(self, threshold: float = F.DEFAULT_PCK_THRESHOLD, auc_max: float = F.DEFAULT_AUC_MAX,
                 auc_steps: int = F.DEFAULT_AUC_STEPS, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        if not threshold > 0:
            raise ValueError(f"threshold must be positive (metres), got {threshold}")
        self.threshold = float(threshold)
        thresholds = torch.cat([torch.tensor([self.threshold], dtype=torch.float64), F.auc_thresholds(auc_max, auc_steps)])
        self.register_buffer("thresholds", thresholds, persistent=False)
        self.add_state("hits", default=torch.zeros(len(thresholds), dtype=torch.int64), dist_reduce_fx="sum")
        self.add_state("count", default=torch.tensor(0, dtype=torch.int64), dist_reduce_fx="sum")

    def update(self, pred: Tensor, target: Tensor, joint_valid: Tensor | None = None,
               frame_valid: Tensor | None = None) -> None:
        """Accumulate one batch: ``pred``/``target (B, T, J, 3)`` m, masks ``(B, T, J)`` / ``(B, T)`` bool."""
        hits, count = F.pck_hits_count(*as_float64(pred, target), self.thresholds, joint_valid, frame_valid)
        accumulate(self, hits=hits, count=count)

    def compute(self) -> dict[str, Tensor]:
        """``{"pck3d": ..., "auc": ...}`` fractions; ValueError when no valid joint was seen."""
        fractions = F.ratio(self.hits.to(torch.float64), self.count, "PCK3D")
        return {"pck3d": fractions[0], "auc": fractions[1:].mean()}
