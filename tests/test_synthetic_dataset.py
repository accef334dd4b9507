"""Synthetic dataset: disjoint deterministic splits, clip windows, hidden labels, caching, headset B, collation."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torch.utils.data import DataLoader

from epfv2_zoo.data.batch import collate_batches
from epfv2_zoo.data.synthetic import SPLITS, SyntheticConfig, SyntheticEgoDataset, sequence_seeds
from epfv2_zoo.data.synthetic.dataset import slice_time

CFG = SyntheticConfig(image_size=(32, 40), clip_len=8, stride=8, sequence_length=24, train_sequences=2,
                      val_sequences=1, test_sequences=1, unlabeled_sequences=1, shifted_sequences=1,
                      headset_b_train_sequences=1, headset_b_test_sequences=1)


def test_splits_have_disjoint_subjects_motions_and_scenes():
    big = dataclasses.replace(CFG, train_sequences=50, unlabeled_sequences=50)
    seen: dict[int, set] = {0: set(), 1: set(), 2: set()}
    for split in SPLITS:
        seeds = [sequence_seeds(big, split, i) for i in range(big.num_sequences(split))]
        for kind in range(3):
            values = {s[kind] for s in seeds}
            assert len(values) == len(seeds), f"repeated seed inside {split}"
            assert not values & seen[kind], f"{split} shares seeds with another split"
            seen[kind] |= values
    assert sequence_seeds(CFG, "train", 0) == sequence_seeds(SyntheticConfig(), "train", 0)
    assert sequence_seeds(CFG, "train", 0) != sequence_seeds(dataclasses.replace(CFG, seed=1), "train", 0)


def test_clip_windows_and_contents():
    ds = SyntheticEgoDataset(CFG, "train")
    assert len(ds) == 2 * 3  # 2 sequences x starts 0, 8, 16
    clip = ds[4]
    assert clip.images.shape == (1, 8, 4, 1, 32, 40)
    assert clip.sequence_ids == ["synthetic/train/0001"]
    assert torch.equal(clip.frame_indices[0], torch.arange(8, 16))
    assert clip.has_labels and clip.joints_2d.shape == (1, 8, 4, 26, 2)
    seq = ds.sequence(1)
    assert torch.equal(slice_time(seq, 8, 16).joints_world, clip.joints_world)
    assert torch.equal(slice_time(seq, 8, 16).images, clip.images)
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_deterministic_across_instances_and_cache_modes():
    a = SyntheticEgoDataset(CFG, "val")[1]
    b = SyntheticEgoDataset(CFG, "val")[1]
    c = SyntheticEgoDataset(dataclasses.replace(CFG, cache=False), "val")[1]
    for other in (b, c):
        assert torch.equal(a.images, other.images)
        assert torch.equal(a.joints_headset, other.joints_headset)


def test_unlabeled_split_never_exposes_labels():
    ds = SyntheticEgoDataset(CFG, "unlabeled")
    item, seq = ds[0], ds.sequence(0)
    for batch in (item, seq):
        assert not batch.has_labels
        assert batch.joints_world is None and batch.joints_2d is None and batch.visibility is None
        assert batch.world_from_headset is not None and batch.images.shape[1] in (8, 24)


def test_headset_b_and_shifted_splits():
    hb = SyntheticEgoDataset(CFG, "headset_b_test")
    assert hb[0].images.shape[2] == 3 and hb.rig.num_views == 3
    shifted = SyntheticEgoDataset(CFG, "shifted")
    test = SyntheticEgoDataset(CFG, "test")
    assert shifted.style != test.style and shifted.rig == test.rig


def test_headset_b_is_worn_as_its_mount():
    """The headset-B splits put the headset where HEADSET_B_MOUNT says relative to the head; headset_b_mount="default"
    keeps the motion and cameras and wears it like the default headset (the cameras-only variant)."""
    from epfv2_zoo.data.synthetic import EGOBODY3M_MOUNT, HEADSET_B_MOUNT, head_from_headset

    own = SyntheticEgoDataset(CFG, "headset_b_test")
    level = SyntheticEgoDataset(dataclasses.replace(CFG, headset_b_mount="default"), "headset_b_test")
    assert own.mount == HEADSET_B_MOUNT and level.mount == EGOBODY3M_MOUNT
    seq = own.sequence(0)
    _, motion = own._motion(0)
    want = motion.world_from_head @ head_from_headset(torch.float32, HEADSET_B_MOUNT)
    torch.testing.assert_close(seq.world_from_headset[0], want, atol=1e-5, rtol=0)
    # Same bodies and cameras, other headset frame: labels differ by the mount change only.
    other = level.sequence(0)
    torch.testing.assert_close(other.joints_world, seq.joints_world)
    diff = (other.joints_headset - seq.joints_headset).norm(dim=-1)
    assert float(diff.mean()) > 0.05  # an 8-degree tilt moves the feet by ~20 cm in the headset frame
    with pytest.raises(ValueError, match="unknown synthetic rig"):
        SyntheticConfig(headset_b_mount="glasses")


#: sequence_seeds(seed 0, split, 0), computed before headset_b_val existed.
FROZEN_SEEDS = {"headset_b_test": (4625441644015172652, 2478813608839590331, 5913581979593994591),
                "train": (2918264622725855778, 4405800739349447345, 2161674727206622604)}


def test_headset_b_validation_split_is_new_data_and_leaves_older_splits_unchanged():
    """headset_b_val was appended to SPLITS: its sequences are its own, and the seeds of every older split (hence
    every published number on them) are what they were before it existed."""
    cfg = dataclasses.replace(CFG, headset_b_val_sequences=2)
    val = {sequence_seeds(cfg, "headset_b_val", i) for i in range(2)}
    others = {sequence_seeds(cfg, s, i) for s in ("headset_b_train", "headset_b_test", "train", "test") for i in range(2)}
    assert not val & others
    assert SyntheticEgoDataset(cfg, "headset_b_val").rig.num_views == 3
    # Frozen seeds of the first sequence of two older splits (computed before headset_b_val was added).
    assert sequence_seeds(cfg, "headset_b_test", 0) == FROZEN_SEEDS["headset_b_test"]
    assert sequence_seeds(cfg, "train", 0) == FROZEN_SEEDS["train"]


def test_dataloader_collates_clips():
    loader = DataLoader(SyntheticEgoDataset(CFG, "train"), batch_size=3, collate_fn=collate_batches)
    batch = next(iter(loader))
    assert batch.images.shape == (3, 8, 4, 1, 32, 40) and len(batch.sequence_ids) == 3


def test_bad_config_raises():
    with pytest.raises(ValueError, match="sequence_length"):
        SyntheticConfig(clip_len=16, sequence_length=8)
    with pytest.raises(ValueError, match="unknown synthetic rig"):
        SyntheticConfig(rig="headset-c")
    with pytest.raises(ValueError, match="unknown split"):
        SyntheticEgoDataset(CFG, "training")
