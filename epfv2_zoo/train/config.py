"""Typed configs of the training layer (LightningCLI parses them from recipes)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from epfv2_zoo.losses import ScheduleConfig


@dataclass
class OptimConfig:
    """AdamW with linear warm-up then a decay schedule; no weight decay on norms, biases and embeddings."""

    lr: float = 1e-3
    weight_decay: float = 5e-4
    betas: tuple[float, float] = (0.9, 0.999)
    warmup_steps: int = 500
    #: ``cosine`` to ``min_lr_ratio * lr``; ``step``: x0.1 at each fraction of training in ``step_milestones``
    #: (EPFv1's recipe: x0.1 at epochs 8 and 10 of 12); ``none``: constant after warm-up.
    decay: Literal["cosine", "step", "none"] = "cosine"
    min_lr_ratio: float = 0.01
    step_milestones: tuple[float, float] = (0.67, 0.83)
    #: torch's fused AdamW kernel (one kernel for every parameter per step; CUDA, and the CPU since torch 2.4): the
    #: same update up to rounding, faster on a GPU.
    fused: bool = False
    #: The image backbone's learning rate as a fraction of ``lr`` (its parameters are those under ``backbone.``); 1.0
    #: trains it at ``lr``. A lower one fine-tunes a pre-trained encoder without unlearning it.
    backbone_lr_scale: float = 1.0

    def __post_init__(self) -> None:
        if not self.backbone_lr_scale > 0:
            raise ValueError(f"backbone_lr_scale must be > 0 (freeze the backbone to stop it), got {self.backbone_lr_scale}")


@dataclass
class PerformanceConfig:
    """Speed switches of the training recipes; each changes results only by floating-point rounding and runs on a CPU.

    Attributes:
        channels_last: the image backbone's weights in NHWC (``torch.channels_last``), the layout GPU convolutions
            (cuDNN, tensor cores) are fastest in; its activations follow the weights' layout.
        compile_backbone: ``torch.compile`` the backbone in place (``nn.Module.compile``, so parameter names and
            checkpoints are unchanged); the first steps pay the compilation.
        compile_mode: ``torch.compile``'s ``mode`` (None: default; ``"max-autotune"`` on a GPU for long runs).
        compile_backend: ``torch.compile``'s ``backend`` (``"inductor"``; ``"eager"`` traces without generating code,
            to check a model compiles, as the CPU test does).
    """

    channels_last: bool = False
    compile_backbone: bool = False
    compile_mode: str | None = None
    compile_backend: str = "inductor"


@dataclass
class LossScheduleConfig:
    """The Eq. 12 schedules as fractions of the run (the step count comes from the trainer).

    ``w_d`` (MSE weight of the refined pose) follows a cosine from ``w_d_start`` to ``w_d_end``, so the Student-t NLL
    term ``1 - w_d`` grows; the uncertainty head's soft-detach factor goes from ``detach_start`` (1 = detached) to
    ``detach_end`` after being held for ``detach_hold_fraction`` of the run.
    """

    w_d_start: float = 1.0
    w_d_end: float = 0.0
    detach_start: float = 1.0
    detach_end: float = 0.0
    detach_hold_fraction: float = 0.0

    def for_steps(self, total_steps: int) -> ScheduleConfig:
        total = max(int(total_steps), 1)
        return ScheduleConfig(total_steps=total, w_d_start=self.w_d_start, w_d_end=self.w_d_end,
                              detach_start=self.detach_start, detach_end=self.detach_end,
                              detach_hold_steps=min(int(self.detach_hold_fraction * total), total - 1))
