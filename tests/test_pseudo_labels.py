"""Offline ALS: pseudo-label litdata shards (parts per rank, resumable, merged), their reader and the student.

A tiny random teacher (``epfv2-tiny`` with 4 views at 64 x 80) labels a tiny synthetic unlabeled split through the
real ``trainer.predict`` + :class:`PseudoLabelWriter`.
"""

from __future__ import annotations

import math

import lightning as L
import pytest
import torch

from epfv2_zoo.data.batch import collate_batches
from epfv2_zoo.data.pseudo_labels import (PARTS, PseudoLabeledClip, PseudoLabelShards, collate_pseudo_labeled,
                                          complete_parts, encode_pseudo_labeled, is_merged, part_keys,
                                          remove_unfinished, write_part)
from epfv2_zoo.data.shards import read_manifest
from epfv2_zoo.data.synthetic import SyntheticConfig
from epfv2_zoo.train.als_offline import EPFv2OfflineALS, OfflineALSDataModule
from epfv2_zoo.train.config import OptimConfig
from epfv2_zoo.train.data import SyntheticDataModule
from epfv2_zoo.train.pseudo_label_writer import PseudoLabeler, PseudoLabelWriter, batch_keys

OVERRIDES = {"num_views": 4, "image_size": [64, 80]}
CFG = SyntheticConfig(image_size=(64, 80), clip_len=4, stride=4, sequence_length=12, train_sequences=1,
                      val_sequences=1, test_sequences=1, unlabeled_sequences=2, shifted_sequences=0,
                      headset_b_train_sequences=0, headset_b_test_sequences=0)
BATCH = 2  # 6 unlabeled clips -> 3 predict batches


def _trainer(**kw) -> L.Trainer:
    return L.Trainer(accelerator="cpu", devices=1, logger=False, enable_checkpointing=False,
                     enable_progress_bar=False, enable_model_summary=False, **kw)


def _datamodule(batch: int = BATCH) -> SyntheticDataModule:
    return SyntheticDataModule(config=CFG, predict_split="unlabeled", eval_batch_size=batch)


class _CountingTeacher(PseudoLabeler):
    """Counts forward passes of the wrapped network."""

    def setup(self, stage: str) -> None:
        self.calls = 0
        if not hasattr(self, "_hooked"):
            self.model.register_forward_hook(lambda *a: setattr(self, "calls", self.calls + 1))
            self._hooked = True


class _DieAfter(L.Callback):
    """The rank dies (an exception) once ``n`` predict batches are done."""

    def __init__(self, n: int) -> None:
        self.n = n

    def on_predict_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0):
        if batch_idx + 1 == self.n:
            raise RuntimeError("rank died")


@pytest.fixture(scope="module")
def teacher_and_expected():
    torch.manual_seed(0)
    teacher = _CountingTeacher(arch="epfv2-tiny", overrides=OVERRIDES, allow_random_weights=True)
    base = _datamodule().dataset("predict")
    # The reference forward runs *before* predict: epfv2_zoo.body.fk caches index tensors (lru_cache) and a first
    # build under predict's inference_mode would make later training in this process fail.
    teacher.eval()
    with torch.no_grad():
        expected = [teacher.model(collate_batches([base[i], base[i + 1]])) for i in range(0, len(base), BATCH)]
    return teacher, base, expected


@pytest.fixture(scope="module")
def labeled_run(tmp_path_factory, teacher_and_expected):
    teacher, base, expected = teacher_and_expected
    out = tmp_path_factory.mktemp("pseudo")
    writer = PseudoLabelWriter(str(out), batches_per_part=1, image_format="raw")
    returned = _trainer(callbacks=[writer]).predict(teacher, datamodule=_datamodule())
    return {"teacher": teacher, "dir": out, "base": base, "expected": expected, "writer": writer,
            "returned": returned, "calls": teacher.calls}


def test_the_shards_hold_every_clip_with_the_teachers_labels(labeled_run):
    out, base, expected = labeled_run["dir"], labeled_run["base"], labeled_run["expected"]
    assert labeled_run["calls"] == 3 and labeled_run["writer"].written == 3
    assert not labeled_run["returned"]  # streaming: predictions are not accumulated
    assert is_merged(out) and not (out / PARTS).exists()
    manifest = read_manifest(out)
    assert manifest.num_clips == 6 and manifest.source["kind"] == "pseudo-labels"
    assert manifest.source["architecture"] == "epfv2-tiny" and manifest.image_format == "raw"
    shards = PseudoLabelShards(out)
    assert len(shards) == len(base) == 6
    for i in range(len(base)):
        clip, ref, exp = shards[i], base[i], expected[i // BATCH]
        assert isinstance(clip, PseudoLabeledClip)
        assert clip.batch.sequence_ids == ref.sequence_ids and torch.equal(clip.batch.frame_indices,
                                                                           ref.frame_indices)
        torch.testing.assert_close(clip.batch.joints_headset[0], exp.joints_headset[i % BATCH])
        torch.testing.assert_close(clip.teacher_uncertainty[0], exp.uncertainty[i % BATCH])
        assert bool(clip.batch.joint_valid.all()) and clip.batch.joints_world is None
        assert clip.batch.joints_2d is None and clip.batch.visibility is None
        assert (clip.batch.images - ref.images).abs().max() <= 0.5 / 255 + 1e-7
        assert torch.equal(clip.batch.world_from_headset, ref.world_from_headset)
        assert torch.equal(clip.batch.rig.params, ref.rig.params)
    batch = collate_pseudo_labeled([shards[0], shards[3]])
    assert batch.batch_size == 2 and batch.teacher_uncertainty.shape == (2, 4, 26, 6)


def test_a_dead_rank_loses_nothing_and_writes_nothing_twice(tmp_path, labeled_run):
    teacher, base = labeled_run["teacher"], labeled_run["base"]
    out = tmp_path / "pl"
    with pytest.raises(RuntimeError, match="rank died"):
        _trainer(callbacks=[PseudoLabelWriter(str(out), batches_per_part=1), _DieAfter(2)]).predict(
            teacher, datamodule=_datamodule())
    assert [p.name for p in complete_parts(out)] == ["r000-p000000", "r000-p000001"] and not is_merged(out)
    (out / PARTS / ".tmp-r000-p000002").mkdir()  # what a rank killed while writing part 2 leaves
    (out / PARTS / ".tmp-r000-p000002" / "chunk-0-0.bin").write_bytes(b"half a chunk")
    with pytest.raises(ValueError, match="changed since they were written"):  # another batching: refused
        _trainer(callbacks=[PseudoLabelWriter(str(out), batches_per_part=1)]).predict(teacher,
                                                                                      datamodule=_datamodule(3))
    writer = PseudoLabelWriter(str(out), batches_per_part=1)
    _trainer(callbacks=[writer]).predict(teacher, datamodule=_datamodule())
    assert teacher.calls == 1 and writer.skipped == 2 and writer.written == 1  # only the lost batch ran again
    shards = PseudoLabelShards(out)
    keys = [batch_keys(shards[i].batch)[0] for i in range(len(shards))]
    assert len(keys) == len(set(keys)) == 6
    assert sorted(keys) == sorted(batch_keys(base[i])[0] for i in range(len(base)))


def test_parts_are_per_rank_and_ordered(tmp_path, labeled_run):
    base, exp = labeled_run["base"], labeled_run["expected"][0]
    sample = encode_pseudo_labeled(base[0], exp.joints_headset[:1], exp.uncertainty[:1], "jpeg")
    for rank, part in ((1, 0), (0, 1), (0, 0)):
        write_part(tmp_path, rank, part, [sample], [[f"clip-{rank}-{part}"]])
    (tmp_path / PARTS / ".tmp-r001-p000001").mkdir()
    (tmp_path / PARTS / ".tmp-r000-p000002").mkdir()
    remove_unfinished(tmp_path, 1)  # rank 1 restarting removes only its own unfinished part
    assert sorted(p.name for p in (tmp_path / PARTS).iterdir()) == [".tmp-r000-p000002", "r000-p000000",
                                                                    "r000-p000001", "r001-p000000"]
    assert [p.name for p in complete_parts(tmp_path)] == ["r000-p000000", "r000-p000001", "r001-p000000"]
    assert part_keys(tmp_path, 1, 0) == [["clip-1-0"]]


def test_bad_input_is_refused(labeled_run):
    base, exp = labeled_run["base"], labeled_run["expected"][0]
    with pytest.raises(ValueError, match="needs the teacher"):
        PseudoLabeler(arch="epfv2-tiny", overrides=OVERRIDES)  # a recipe run without init_from
    with pytest.raises(ValueError, match="batches_per_part"):
        PseudoLabelWriter("x", batches_per_part=0)
    with pytest.raises(ValueError, match="image_format"):
        PseudoLabelWriter("x", image_format="png")
    with pytest.raises(ValueError, match=r"joints_headset must be \(B, T, J, 3\)"):
        encode_pseudo_labeled(base[0], exp.joints_headset[:1, :2], None)
    with pytest.raises(ValueError, match="uncertainty must be"):
        encode_pseudo_labeled(base[0], exp.joints_headset[:1], exp.uncertainty[:1, ..., :3])
    no_unc = PseudoLabeledClip(base[0], None)
    with pytest.raises(ValueError, match="present in some clips"):
        collate_pseudo_labeled([no_unc, PseudoLabeledClip(base[1], exp.uncertainty[:1])])


def test_offline_als_student_trains_finite(labeled_run):
    torch.manual_seed(0)
    student = EPFv2OfflineALS(arch="epfv2-tiny", overrides=OVERRIDES, optim=OptimConfig(warmup_steps=1))
    assert not any(n.startswith("teacher") for n, _ in student.named_modules())
    dm = OfflineALSDataModule(shard_dir=str(labeled_run["dir"]), config=CFG, batch_size=2, max_eval_clips=1)
    losses = []

    class Record(L.Callback):
        def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
            assert isinstance(batch["unlabeled"], PseudoLabeledClip)
            losses.append({k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("train")})

    _trainer(fast_dev_run=2, callbacks=[Record()]).fit(student, datamodule=dm)
    assert len(losses) == 2
    for m in losses:
        assert all(math.isfinite(v) for v in m.values())
        assert m["train/l_uncertainty"] > 0 and m["train/l_unlabeled"] != 0  # Eq. 12's NLL term may be negative
        expect = m["train/loss"] + 0.5 * m["train/l_unlabeled"] + 0.1 * m["train/l_uncertainty"]
        assert m["train/l_semi"] == pytest.approx(expect, rel=1e-5)
