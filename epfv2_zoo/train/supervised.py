"""Supervised EPFv2 training (the Lightning "system"; the network stays a plain ``nn.Module``).

The module owns optimisation, losses and metrics; it never builds datasets (DataModules do). Batches are
:class:`~epfv2_zoo.data.batch.EgoBatch`. The objective is Eq. 12 with the cosine ``w_d`` and soft-detach schedules;
metrics are reported in centimetres in the headset frame (EgoBody3M convention) unless ``metric_units`` says otherwise.

Checkpoints carry, besides Lightning's own keys, ``checkpoint["epfv2"] = {"model_config": EPFv2Config dict, "rig": Rig
dict or None, "metrics": {...}, "recipe": str or None, "run_config": the run's LightningCLI config (YAML) or None}``,
which is what ``epfv2 publish`` reads. Only the model being
trained is saved (a teacher never is).
"""

from __future__ import annotations

import math
import re
from typing import Any, Literal

import lightning as L
import torch
from torch import nn

from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.losses import EPFv2LossConfig, epfv2_loss
from epfv2_zoo.metrics import PoseMetrics
from epfv2_zoo.metrics.reprojection import ProposalReprojectionError
from epfv2_zoo.models.build import build_epfv2
from epfv2_zoo.models.registry import apply_overrides, get_config, legacy_size_override
from epfv2_zoo.train.config import LossScheduleConfig, OptimConfig, PerformanceConfig

Tensor = torch.Tensor


def label_mask(batch: EgoBatch) -> Tensor:
    """``(B, T, J)`` bool: the labels that count (valid joint in a valid frame)."""
    mask = batch.joint_valid
    if mask is None:
        mask = torch.ones(batch.joints_headset.shape[:3], dtype=torch.bool, device=batch.joints_headset.device)
    if batch.frame_valid is not None:
        mask = mask & batch.frame_valid[..., None]
    return mask


def parameter_groups(module: nn.Module, weight_decay: float, lr: float | None = None,
                     backbone_lr_scale: float = 1.0) -> list[dict[str, Any]]:
    """AdamW groups: no weight decay on biases, norm weights, embeddings and other 1-D or learned-token parameters.

    With ``lr`` and a ``backbone_lr_scale`` other than 1, the parameters named ``backbone.*`` or ``*.backbone.*`` get
    groups of their own at ``lr * backbone_lr_scale``. Empty groups are left out.
    """
    groups: dict[tuple[bool, bool], list[nn.Parameter]] = {}
    for name, p in module.named_parameters():
        if not p.requires_grad:
            continue
        no_decay = p.ndim <= 1 or name.endswith(".bias") or "embedding" in name or "norm" in name.lower()
        in_backbone = backbone_lr_scale != 1.0 and (name.startswith("backbone.") or ".backbone." in name)
        groups.setdefault((no_decay, in_backbone), []).append(p)
    out = []
    for (no_decay, in_backbone), params in sorted(groups.items()):
        group: dict[str, Any] = {"params": params, "weight_decay": 0.0 if no_decay else weight_decay}
        if in_backbone:
            if lr is None:
                raise ValueError("parameter_groups: a backbone_lr_scale needs the base lr")
            group["lr"] = lr * backbone_lr_scale
        out.append(group)
    return out


def lr_lambda(cfg: OptimConfig, total_steps: int):
    """Multiplier of the base learning rate at a step: linear warm-up, then the configured decay."""
    total = max(int(total_steps), 1)

    def f(step: int) -> float:
        if cfg.warmup_steps > 0 and step < cfg.warmup_steps:
            return (step + 1) / cfg.warmup_steps
        if cfg.decay == "none":
            return 1.0
        if cfg.decay == "step":
            return 0.1 ** sum(step >= m * total for m in cfg.step_milestones)
        progress = min(max((step - cfg.warmup_steps) / max(total - cfg.warmup_steps, 1), 0.0), 1.0)
        return cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * progress))

    return f


def adamw_with_schedule(module: nn.Module, cfg: OptimConfig, total_steps: int) -> dict[str, Any]:
    """Lightning's ``configure_optimizers`` answer: AdamW on :func:`parameter_groups` (fused when ``cfg.fused``) and the
    per-step :func:`lr_lambda` schedule."""
    groups = parameter_groups(module, cfg.weight_decay, cfg.lr, cfg.backbone_lr_scale)
    opt = torch.optim.AdamW(groups, lr=cfg.lr, betas=cfg.betas, fused=True if cfg.fused else None)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(cfg, total_steps))
    return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}


def apply_performance(backbone: nn.Module, cfg: PerformanceConfig) -> None:
    """:class:`PerformanceConfig`'s switches on the image backbone, in place (parameter names unchanged)."""
    if cfg.channels_last:
        backbone.to(memory_format=torch.channels_last)
    if cfg.compile_backbone:
        backbone.compile(mode=cfg.compile_mode, backend=cfg.compile_backend)


class FusedAwareClipping:
    """LightningModule mixin: gradient clipping that also works with ``optim.fused`` under ``bf16-mixed``.

    Lightning refuses to clip with a fused optimizer under any mixed precision, because under fp16 the fused step
    unscales the gradients itself. ``bf16-mixed`` has no gradient scaler, so the gradients are the true ones and
    clipping them here is exact; fp16 with a scaler keeps Lightning's check.
    """

    def configure_gradient_clipping(self, optimizer, gradient_clip_val=None, gradient_clip_algorithm=None) -> None:
        scaler = getattr(self.trainer.precision_plugin, "scaler", None)
        if gradient_clip_val and self.optim_cfg.fused and scaler is None:
            params = [p for group in optimizer.param_groups for p in group["params"]]
            if gradient_clip_algorithm in (None, "norm"):
                torch.nn.utils.clip_grad_norm_(params, gradient_clip_val)
            else:
                torch.nn.utils.clip_grad_value_(params, gradient_clip_val)
            return
        super().configure_gradient_clipping(optimizer, gradient_clip_val, gradient_clip_algorithm)


def restrict_trainable(model: nn.Module, patterns: list[str]) -> None:
    """Freeze every parameter of ``model`` whose name matches none of ``patterns`` (``re.search``); ValueError for a
    pattern that matches no parameter name (a typo would otherwise freeze the whole network silently)."""
    names = [n for n, _ in model.named_parameters()]
    regexes = [re.compile(p) for p in patterns]
    unused = [r.pattern for r in regexes if not any(r.search(n) for n in names)]
    if unused:
        raise ValueError(f"trainable patterns {unused} match no parameter; names look like {names[:4]} ...")
    for name, p in model.named_parameters():
        if not any(r.search(name) for r in regexes):
            p.requires_grad_(False)


class EPFv2Supervised(FusedAwareClipping, L.LightningModule):
    """Train an EPFv2 architecture on labeled clips.

    Args:
        arch: registered architecture name (``epfv2_zoo.list_models()``).
        overrides: config overrides in the registry's ``a__b`` form, e.g. ``{"decoder__temporal": false}`` (each
            ablation of the paper is one such switch); type-checked against the config.
        init_from: start from published weights (name, ``hf-hub:org/repo@rev`` or folder; through ``epfv2_zoo.load``);
            ``arch`` must be their architecture, and ``overrides`` apply to their own config.
        encoder_from: initialise the backbone from an encoder heatmap pre-training checkpoint (strict load,
            explicit prefix remap; ``epfv2_zoo.models.encoder_io``). Not together with ``init_from`` (ValueError).
        freeze_backbone: keep the image encoder's weights fixed (fine-tuning on little data, a two-stage recipe's
            second stage).
        frozen_bn_stats: the running statistics of the BatchNorm layers whose weights are all frozen
            (``freeze_backbone``, ``trainable``): ``fixed`` (a frozen part is frozen whole: those layers stay in
            eval mode) or ``updated`` from the training batches (the layers train, their weights stay fixed; how the
            bundled synthetic weights' second stages were trained).
        trainable: train only the parameters whose name matches one of these regular expressions (``re.search`` on
            ``model.named_parameters()`` names), e.g. ``["^camera_embedding_", "cross_attn\\.out_proj\\."]`` for the
            rig-dependent parts only; every pattern must match something. None = all (minus a frozen backbone).
        loss: Eq. 12 weights (``lambda_pos = 1``, ``lambda_jerk = 0.8``).
        schedule: the ``w_d`` and soft-detach schedules.
        optim: AdamW and its learning-rate schedule (``fused: true`` for torch's fused kernel).
        performance: channels-last and ``torch.compile`` switches for the backbone (GPU runs; they run on a CPU too).
        metric_units: ``cm`` (EgoBody3M) or ``mm`` (Ego4View).
        recipe: free-text name of the recipe, stored in checkpoints and model cards.
    """

    #: the validation metric the best checkpoint keeps the lowest of (epfv2_zoo.train.callbacks.BestCheckpoint)
    best_metric = "val/mpjpe"

    def __init__(self, arch: str = "epfv2-tiny", overrides: dict[str, Any] | None = None, init_from: str | None = None,
                 encoder_from: str | None = None, freeze_backbone: bool = False, loss: EPFv2LossConfig | None = None,
                 schedule: LossScheduleConfig | None = None, optim: OptimConfig | None = None,
                 metric_units: Literal["cm", "mm"] = "cm", recipe: str | None = None,
                 trainable: list[str] | None = None, performance: PerformanceConfig | None = None,
                 frozen_bn_stats: Literal["fixed", "updated"] = "fixed") -> None:
        super().__init__()
        if init_from is not None and encoder_from is not None:
            raise ValueError(f"init_from ({init_from!r}) and encoder_from ({encoder_from!r}) both set the backbone: the "
                             "encoder would silently replace the published one. Set encoder_from to null to start from "
                             "init_from, or init_from to null to start from the encoder")
        self.save_hyperparameters()
        if frozen_bn_stats not in ("fixed", "updated"):
            raise ValueError(f"frozen_bn_stats is 'fixed' or 'updated', got {frozen_bn_stats!r}")
        self.frozen_bn_stats = frozen_bn_stats
        self.loss_cfg = loss or EPFv2LossConfig()
        self.schedule_cfg = schedule or LossScheduleConfig()
        self.optim_cfg = optim or OptimConfig()
        self.model = self._build_model(arch, overrides or {}, init_from)
        if encoder_from is not None:
            from epfv2_zoo.models.encoder_io import apply_encoder_init

            apply_encoder_init(self.model, encoder_from)
        if not self.model.cfg.heads.uncertainty and self.loss_cfg.use_uncertainty:
            self.loss_cfg = EPFv2LossConfig(lambda_pos=self.loss_cfg.lambda_pos, lambda_jerk=self.loss_cfg.lambda_jerk,
                                            nu=self.loss_cfg.nu, use_uncertainty=False)
        if freeze_backbone:
            for p in self.model.backbone.parameters():
                p.requires_grad_(False)
        if trainable is not None:
            restrict_trainable(self.model, trainable)
        # Lightning does not call train() before fitting (it keeps the mode a module was built in), so the frozen
        # BatchNorm layers are put in eval mode here as well as in train() below
        self.train(self.training)
        apply_performance(self.model.backbone, performance or PerformanceConfig())
        self.rig_dict: dict | None = None
        self.recipe = recipe
        self.val_metrics = PoseMetrics.from_skeleton(self.model.skeleton, units=metric_units, pa_mpjpe=True,
                                                      uncertainty=self.model.cfg.heads.uncertainty)
        self.test_metrics = PoseMetrics.from_skeleton(self.model.skeleton, units=metric_units, pa_mpjpe=True,
                                                       uncertainty=self.model.cfg.heads.uncertainty)
        self.val_proposal_2d, self.test_proposal_2d = ProposalReprojectionError(), ProposalReprojectionError()
        self.last_metrics: dict[str, float] = {}

    @staticmethod
    def _build_model(arch: str, overrides: dict[str, Any], init_from: str | None):
        if init_from is None:
            return build_epfv2(get_config(arch, **overrides))
        from epfv2_zoo.hub import load
        from epfv2_zoo.models.adapt import adapt_to_config

        start = load(init_from)
        if start.cfg.name != arch:
            raise ValueError(f"init_from {init_from!r} holds architecture {start.cfg.name!r}, but arch is {arch!r}: "
                             f"set arch to {start.cfg.name!r}")
        # The overrides change the weights' own config, which may differ from the registered one (a weight record's
        # overrides: epfv2-mnv4s.synth's input size, token level, window and head), so a fine-tuning recipe states
        # only what it changes (e.g. num_views).
        return adapt_to_config(start, apply_overrides(start.cfg, legacy_size_override(overrides))).train()

    @property
    def image_size(self) -> tuple[int, int]:
        """The network's input size ``(H, W)`` (its config's ``image_size``): the size of every view, which the CLI
        gives the DataModule (:mod:`epfv2_zoo.train.cli`)."""
        return tuple(self.model.cfg.image_size)

    def train(self, mode: bool = True) -> "EPFv2Supervised":
        """Lightning's train/eval switch; with ``frozen_bn_stats="fixed"`` BatchNorm layers whose parameters are all
        frozen stay in eval mode, so a frozen part keeps its running statistics too (they are weights as much as the
        affine ones)."""
        super().train(mode)
        if mode and self.frozen_bn_stats == "fixed":
            for m in self.model.modules():
                params = list(m.parameters(recurse=False))
                if isinstance(m, nn.modules.batchnorm._BatchNorm) and params and not any(p.requires_grad for p in params):
                    m.eval()
        return self

    # ------------------------------------------------------------------------------------------------ schedules
    @property
    def total_steps(self) -> int:
        trainer = getattr(self, "_trainer", None)
        if trainer is None:
            return 1
        if trainer.max_steps and trainer.max_steps > 0:
            return trainer.max_steps
        return max(int(trainer.estimated_stepping_batches), 1)

    def current_schedules(self) -> tuple[float, float]:
        sched = self.schedule_cfg.for_steps(self.total_steps)
        step = self.global_step
        return sched.w_d(step), sched.detach_alpha(step)

    # ------------------------------------------------------------------------------------------------- steps
    def forward(self, batch: EgoBatch):
        return self.model(batch)

    def transfer_batch_to_device(self, batch: Any, device: torch.device, dataloader_idx: int) -> Any:
        if isinstance(batch, EgoBatch):
            return batch.to(device)
        if isinstance(batch, dict):
            return {k: self.transfer_batch_to_device(v, device, dataloader_idx) for k, v in batch.items()}
        return super().transfer_batch_to_device(batch, device, dataloader_idx)

    def supervised_loss(self, batch: EgoBatch, targets: Tensor | None = None, mask: Tensor | None = None,
                        prefix: str = "train"):
        """Eq. 12 on ``batch`` against its labels (or ``targets``, e.g. pseudo-labels); returns (loss, output)."""
        w_d, alpha = self.current_schedules()
        self.model.uncertainty_detach = alpha
        out = self.model(batch)
        target = batch.joints_headset if targets is None else targets
        if target is None:
            raise ValueError("supervised_loss needs labels: the batch has no joints_headset and no targets were given")
        mask = label_mask(batch) if mask is None else mask
        loss = epfv2_loss(out.proposal, out.joints_headset, out.cholesky, target, mask, w_d, self.loss_cfg)
        bs = batch.batch_size
        self.log(f"{prefix}/loss", loss.total, prog_bar=prefix == "train", batch_size=bs)
        for k, v in loss.terms.items():
            self.log(f"{prefix}/{k}", v, batch_size=bs)
        return loss.total, out

    def training_step(self, batch: EgoBatch, batch_idx: int) -> Tensor:
        loss, _ = self.supervised_loss(batch)
        w_d, alpha = self.current_schedules()
        self.log("train/w_d", w_d, batch_size=batch.batch_size)
        self.log("train/detach", alpha, batch_size=batch.batch_size)
        return loss

    def _evaluate(self, batch: EgoBatch, metrics: PoseMetrics, proposal_2d: ProposalReprojectionError) -> None:
        self.model.uncertainty_detach = 1.0
        out = self.model(batch)
        metrics.update(out.joints_headset, batch.joints_headset, batch.joint_valid, batch.frame_valid,
                       chol=out.cholesky)
        if batch.joints_2d is not None and batch.visibility is not None:
            proposal_2d.update(out.proposal_2d, out.proposal_2d_valid, batch.joints_2d, batch.visibility,
                               batch.joint_valid, batch.frame_valid)

    def validation_step(self, batch: EgoBatch, batch_idx: int) -> None:
        self._evaluate(batch, self.val_metrics, self.val_proposal_2d)

    def test_step(self, batch: EgoBatch, batch_idx: int) -> None:
        self._evaluate(batch, self.test_metrics, self.test_proposal_2d)

    def _log_metrics(self, metrics: PoseMetrics, prefix: str) -> None:
        values = {f"{prefix}/{k}": float(v) for k, v in metrics.compute().items()}
        metrics.reset()
        proposal_2d = self.val_proposal_2d if prefix == "val" else self.test_proposal_2d
        if proposal_2d.has_data:  # labels with 2D joints (synthetic rig, EgoBody3M)
            values[f"{prefix}/proposal_2d_error_px"] = float(proposal_2d.compute())
        proposal_2d.reset()
        if self.trainer.sanity_checking:  # the untrained model's numbers must not reach checkpoints or cards
            return
        self.log_dict(values, prog_bar=False, sync_dist=False)
        self.last_metrics.update(values)

    def on_validation_epoch_end(self) -> None:
        self._log_metrics(self.val_metrics, "val")

    def on_test_epoch_end(self) -> None:
        self._log_metrics(self.test_metrics, "test")

    def predict_step(self, batch: EgoBatch, batch_idx: int, dataloader_idx: int = 0) -> dict[str, Any]:
        out = self.model(batch)
        return {"sequence_ids": batch.sequence_ids, "frame_indices": batch.frame_indices,
                "joints_headset": out.joints_headset, "joints_world": out.joints_world, "cholesky": out.cholesky,
                "uncertainty": out.uncertainty}

    # ------------------------------------------------------------------------------------------------ optim
    def configure_optimizers(self):
        return adamw_with_schedule(self.model, self.optim_cfg, self.total_steps)

    # ------------------------------------------------------------------------------------------------ checkpoint
    def on_fit_start(self) -> None:
        dm = getattr(self.trainer, "datamodule", None)
        rig = getattr(dm, "default_rig", None) if dm is not None else None
        if rig is not None:
            self.rig_dict = rig.to_dict()

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["state_dict"] = {k: v for k, v in checkpoint["state_dict"].items() if not k.startswith("teacher.")}
        checkpoint["epfv2"] = {"model_config": self.model.cfg.to_dict(), "rig": self.rig_dict,
                               "metrics": dict(self.last_metrics), "recipe": self.recipe,
                               "run_config": getattr(self, "run_config", None)}

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        meta = checkpoint.get("epfv2", {})
        self.rig_dict = meta.get("rig")
        self.last_metrics = dict(meta.get("metrics", {}))
