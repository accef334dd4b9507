"""Training from shards: a run killed mid-epoch resumes with the batch after its checkpoint and the epochs of an
uninterrupted run (in process, and SIGKILLed through the real CLI), and under DDP (2 CPU processes, gloo) the ranks
split an epoch."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import lightning as L
import pytest
import torch
import yaml

from epfv2_zoo.recipes import RECIPES_DIR

REPO = Path(__file__).resolve().parents[1]
TINY = str(RECIPES_DIR / "synthetic_tiny.yaml")
ENV = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1")


def shard_data(tmp_path: Path, train: Path, batch_size: int) -> str:
    path = tmp_path / "shard_data.yaml"
    path.write_text(yaml.safe_dump({"class_path": "epfv2_zoo.train.data.ShardDataModule",
                                    "init_args": {"train": str(train), "batch_size": batch_size, "num_workers": 0}}))
    return str(path)


def fit_cmd(root: Path, data: str, *extra: str) -> list[str]:
    return [sys.executable, "-m", "epfv2_zoo.cli", "fit", "--config", TINY, "--data", data,
            "--trainer.limit_val_batches", "0", "--trainer.enable_progress_bar", "false", "--trainer.logger", "false",
            "--trainer.default_root_dir", str(root), "--trainer.callbacks.every_n_train_steps", "1",
            "--trainer.callbacks.save_top_k", "-1",
            "--trainer.callbacks+=epfv2_zoo.train.callbacks.BatchLog", *extra]


def batches(root: Path, rank: int = 0) -> list[dict]:
    lines = (root / "batches" / f"rank{rank}.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines]


class Killed(Exception):
    """What :class:`KillAt` raises: the process's end, as far as the checkpoints on disk are concerned."""


class KillAt(L.Callback):
    """Raise :class:`Killed` before the batch of ``global_step == step`` (its predecessors' checkpoints written)."""

    def __init__(self, step: int) -> None:
        self.step = step

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if trainer.global_step == self.step:
            raise Killed


class Recorder(L.LightningModule):
    """One parameter, no real loss: records ``(global_step, current_epoch, clips)`` of every training batch."""

    def __init__(self) -> None:
        super().__init__()
        self.weight = torch.nn.Parameter(torch.zeros(1))
        self.seen: list[tuple[int, int, list[str]]] = []

    def training_step(self, batch, batch_idx):
        self.seen.append((self.global_step, self.current_epoch, batch.clip_keys()))
        return (self.weight ** 2).sum()

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


def fit_in_process(root: Path, train: Path, *callbacks: L.Callback, ckpt_path: str | None = None) -> Recorder:
    """8 steps of :class:`Recorder` over ``train`` (6 clips, batch 2: 3 steps an epoch), a checkpoint every step."""
    from epfv2_zoo.train.data import ShardDataModule

    every_step = L.pytorch.callbacks.ModelCheckpoint(root, "{step}", every_n_train_steps=1, save_top_k=-1)
    trainer = L.Trainer(max_steps=8, limit_val_batches=0, logger=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu", default_root_dir=root,
                        callbacks=[every_step, *callbacks])
    module = Recorder()
    try:
        trainer.fit(module, ShardDataModule(train=str(train), batch_size=2, num_workers=0), ckpt_path=ckpt_path)
    except Killed:
        pass
    return module


def test_a_run_resumed_mid_epoch_counts_its_epochs_as_an_uninterrupted_one(smoke_shards, tmp_path):
    """litdata's loader left its restore flag set after the resumed epoch: Lightning ran an empty epoch after it and
    reported epoch 2 as 3 (epfv2_zoo.train.streaming)."""
    _, train = smoke_shards("train")
    reference = fit_in_process(tmp_path / "full", train).seen
    killed = fit_in_process(tmp_path / "killed", train, KillAt(5)).seen
    resumed = fit_in_process(tmp_path / "killed", train, ckpt_path=str(tmp_path / "killed" / "step=4.ckpt")).seen
    assert [(s, e) for s, e, _ in reference] == [(0, 0), (1, 0), (2, 0), (3, 1), (4, 1), (5, 1), (6, 2), (7, 2)]
    assert killed[:4] + resumed == reference  # resumed mid-epoch 1 (its second batch), into epoch 2 = the 3rd


@pytest.mark.slow
def test_a_killed_run_resumes_mid_epoch_with_the_same_batches(smoke_shards, tmp_path):
    _, train = smoke_shards("train")  # 6 clips, batch 2: 3 steps per epoch
    data = shard_data(tmp_path, train, batch_size=2)
    steps = ["--trainer.max_steps", "8"]
    full = subprocess.run(fit_cmd(tmp_path / "full", data, *steps), env=ENV, cwd=REPO, capture_output=True, text=True,
                          timeout=600)
    assert full.returncode == 0, full.stderr[-3000:]

    killed = tmp_path / "killed"
    proc = subprocess.Popen(fit_cmd(killed, data, *steps), env=ENV, cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if killed.exists() and list(killed.rglob("*step=5.ckpt")):  # so the step-4 file is complete
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed: " + proc.stderr.read().decode()[-2000:]
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    ckpt = next(killed.rglob("*step=4.ckpt"))
    state = torch.load(ckpt, weights_only=False, map_location="cpu")
    assert state["global_step"] == 4 and state["loops"]["fit_loop"]["state_dict"]["combined_loader"]  # loader state

    before = [b for b in batches(killed) if b["step"] < 4]
    (killed / "batches" / "rank0.jsonl").unlink()
    resumed = subprocess.run(fit_cmd(killed, data, *steps, "--ckpt_path", str(ckpt)), env=ENV, cwd=REPO,
                             capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    reference = batches(tmp_path / "full")
    assert [b["step"] for b in reference] == list(range(8))
    assert before + batches(killed) == reference  # step, Lightning's epoch and clips of every batch
    assert reference[1]["epoch"] == 0 and reference[4]["epoch"] == 1  # the resume point is mid-epoch 1
    assert sorted(c for b in reference[:3] for c in b["clips"]) == sorted(c for b in reference[3:6] for c in b["clips"])
    assert [b["clips"] for b in reference[:3]] != [b["clips"] for b in reference[3:6]]  # reshuffled per epoch


@pytest.mark.slow
def test_ddp_ranks_split_an_epoch_between_them(smoke_shards, tmp_path):
    source, train = smoke_shards("train")
    data = shard_data(tmp_path, train, batch_size=1)
    cmd = fit_cmd(tmp_path, data, "--trainer.max_epochs", "1", "--trainer.strategy", "ddp", "--trainer.devices", "2",
                  "--trainer.accelerator", "cpu")
    proc = subprocess.run(cmd, env=ENV, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    seen = [[c for b in batches(tmp_path, rank) for c in b["clips"]] for rank in (0, 1)]
    reference = source.build()
    every_clip = sorted(f"{reference[i].sequence_ids[0]}@{int(reference[i].frame_indices[0, 0])}"
                        for i in range(len(reference)))
    assert len(seen[0]) == len(seen[1]) == 3
    assert not set(seen[0]) & set(seen[1])
    assert sorted(seen[0] + seen[1]) == every_clip
