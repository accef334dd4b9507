"""Synthetic egocentric clips as a torch ``Dataset`` of :class:`~epfv2_zoo.data.batch.EgoBatch` (B = 1).

Splits (:data:`SPLITS`), all deterministic functions of ``SyntheticConfig.seed``:

* ``train`` / ``val`` / ``test``: labelled clips on ``cfg.rig`` in ``cfg.domain``;
* ``unlabeled``: the same kind of data for the auto-labelling system; its items go through
  :meth:`EgoBatch.without_labels`, so labels are never exposed;
* ``shifted``: the ``"shifted"`` appearance domain (other textures, lighting, noise);
* ``held_out``: test sequences made only of the motion kinds in ``held_out_kinds``, which no other split contains:
  how far a model generalises beyond the motions it was trained on;
* ``headset_b_train`` / ``headset_b_val`` / ``headset_b_test``: the 3-camera
  :func:`~epfv2_zoo.data.synthetic.rigs.headset_b_rig`, worn as :data:`~epfv2_zoo.data.synthetic.rigs.HEADSET_B_MOUNT`
  (``headset_b_mount``); the validation split picks fine-tuning settings without touching the test split.

Motion from files: with ``motion_dir`` (a folder of BVH / ASF-AMC clips, :mod:`~epfv2_zoo.data.synthetic.mocap`),
each sequence of the ``motion_splits`` replays a window of a random file, retargeted onto its subject, with
probability ``motion_ratio`` (drawn from its motion seed), and procedural motion otherwise. The test splits stay
procedural by default, so a benchmark does not score clips of the files a model trained on.

Every sequence has its own subject, motion and scene seeds drawn from ``numpy.random.SeedSequence([seed,
split code, index])``, so splits never share a subject or a motion. Clips are windows of ``clip_len``
frames every ``stride`` frames of each ``sequence_length``-frame sequence.

Caching: with ``cache=True`` each sequence is rendered once, on first access, and kept in memory with
images quantised to 8 bits (``T * V * H * W`` bytes, ~7 MB for 150 frames of 4 views at 96 x 120); later
clips are slices, so training is not renderer-bound. With ``cache=False`` only motions are kept and each
clip's frames are rendered on demand (identical pixels: noise and exposure depend on the frame index only;
the same 8-bit quantisation is applied). Caches are per process (DataLoader workers each fill their own).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.data.input_size import as_size, required_image_size
from epfv2_zoo.data.synthetic.asf_amc import CMU_FPS
from epfv2_zoo.data.synthetic.headset import headset_pose
from epfv2_zoo.data.synthetic.mocap import find_motion_files, motion_library
from epfv2_zoo.data.synthetic.motion import ACTIVITIES, Motion, all_kinds, generate_motion
from epfv2_zoo.data.synthetic.motion_layers import LayerConfig
from epfv2_zoo.data.synthetic.rigs import EGOBODY3M_LIKE_RIG, HEADSET_B_RIG, get_mount, get_rig, rig_name
from epfv2_zoo.data.synthetic.scene import get_style, sample_scene
from epfv2_zoo.data.synthetic.sequence import render_motion
from epfv2_zoo.data.synthetic.subject import Subject, sample_subject
from epfv2_zoo.geometry.transforms import apply_transform, invert_transform

#: Split names; each split's seed code is its position (new splits go at the end, so older splits keep their data).
SPLITS = ("train", "val", "test", "unlabeled", "shifted", "headset_b_train", "headset_b_test", "headset_b_val",
          "held_out")
_SPLIT_CODE = {name: i + 1 for i, name in enumerate(SPLITS)}
#: EgoBatch fields with a time axis at dimension 1.
_TIME_FIELDS = ("images", "world_from_headset", "joints_world", "joints_headset", "joints_2d", "visibility",
                "joint_valid", "frame_valid", "frame_indices")


@dataclass(frozen=True)
class SyntheticConfig:
    """Synthetic data settings.

    Attributes:
        image_size: ``(H, W)`` of every view: the model's input size (the paper's EgoBody3M setting is
            ``(256, 320)``). ``None`` (the default): the DataModule's, which ``epfv2 fit`` takes from the model
            (:mod:`epfv2_zoo.data.input_size`); a dataset built from a config without a size is a ValueError.
        clip_len: frames per clip T.
        stride: frames between consecutive clip starts.
        sequence_length: frames per rendered sequence (>= clip_len).
        train_sequences ... headset_b_val_sequences: sequences per split.
        rig: ``"synthetic_egobody3m"`` (EgoBody3M-like, 4 views) or ``"synthetic_headset_b"`` (3 views) for the
            non-headset-B splits; the aliases ``"default"`` / ``"headset-b"`` name the same rigs.
        motion_kinds: the procedural motion repertoire: ``"classic"`` (the ten :data:`~epfv2_zoo.data.synthetic.motion.
            ACTIVITIES`, the default and what the bundled weights saw), ``"wide"`` (every kind of
            :func:`~epfv2_zoo.data.synthetic.motion.all_kinds`), or a comma-separated list of kinds.
        held_out_kinds: kinds left out of every split but ``held_out``, which holds only them.
        limb_layers: blend arm and leg motion drawn independently of the activities over every procedural sequence
            (:mod:`~epfv2_zoo.data.synthetic.motion_layers`), so the headset trajectory does not announce the limbs;
            ``False`` (the default) is the motion the bundled ``epfv2-small.synth`` was trained on.
        motion_dir: a folder of mocap files to mix in (module docstring); ``None`` = procedural motion only.
        motion_ratio: the fraction of ``motion_splits`` sequences whose motion comes from ``motion_dir``.
        motion_splits: the splits that take motion from ``motion_dir``.
        amc_fps: the frame rate of the folder's AMC files (they do not store one; CMU: 120).
        headset_b_mount: how headset B is worn in its splits: ``"synthetic_headset_b"`` (its own mount, the default)
            or ``"synthetic_egobody3m"`` (worn like the default headset: only the cameras differ); aliases as ``rig``.
        domain: ``"default"`` or ``"shifted"`` appearance for the non-shifted splits.
        channels: 1 (monochrome) or 3 (RGB).
        seed: master seed.
        cache: keep rendered sequences in memory (module docstring).
    """

    image_size: tuple[int, int] | None = None
    clip_len: int = 16
    stride: int = 8
    sequence_length: int = 150
    train_sequences: int = 8
    val_sequences: int = 2
    test_sequences: int = 2
    unlabeled_sequences: int = 8
    shifted_sequences: int = 2
    headset_b_train_sequences: int = 4
    headset_b_test_sequences: int = 2
    headset_b_val_sequences: int = 0
    held_out_sequences: int = 0
    rig: str = EGOBODY3M_LIKE_RIG
    headset_b_mount: str = HEADSET_B_RIG
    domain: str = "default"
    channels: int = 1
    seed: int = 0
    cache: bool = True
    motion_kinds: str = "classic"
    held_out_kinds: tuple[str, ...] = ()
    limb_layers: bool = False
    motion_dir: str | None = None
    motion_ratio: float = 0.5
    motion_splits: tuple[str, ...] = ("train", "val", "unlabeled")
    amc_fps: float = CMU_FPS

    def __post_init__(self) -> None:
        object.__setattr__(self, "image_size", as_size(self.image_size))
        object.__setattr__(self, "held_out_kinds", tuple(self.held_out_kinds))
        object.__setattr__(self, "motion_splits", tuple(self.motion_splits))
        if not 0.0 <= self.motion_ratio <= 1.0:
            raise ValueError(f"motion_ratio must be in [0, 1], got {self.motion_ratio}")
        bad_splits = [s for s in self.motion_splits if s not in SPLITS]
        if bad_splits:
            raise ValueError(f"motion_splits names unknown splits {bad_splits}; known: {list(SPLITS)}")
        if self.amc_fps <= 0:
            raise ValueError(f"amc_fps must be > 0, got {self.amc_fps}")
        if self.motion_dir is not None:
            find_motion_files(self.motion_dir)  # a missing or empty folder fails here, not mid-training
        known = all_kinds()
        unknown = [k for k in (*self._repertoire(), *self.held_out_kinds) if k not in known]
        if unknown:
            raise ValueError(f"unknown motion kinds {unknown}; known: {list(known)}")
        if self.held_out_sequences and not self.held_out_kinds:
            raise ValueError("held_out_sequences > 0 needs held_out_kinds (the kinds the held_out split is made of)")
        if self.held_out_kinds and not set(self._repertoire()) - set(self.held_out_kinds):
            raise ValueError(f"held_out_kinds {list(self.held_out_kinds)} leave no kind to train on")
        if self.clip_len < 1 or self.stride < 1:
            raise ValueError(f"clip_len and stride must be >= 1, got {self.clip_len}, {self.stride}")
        if self.sequence_length < self.clip_len:
            raise ValueError(f"sequence_length ({self.sequence_length}) must be >= clip_len ({self.clip_len})")
        for split in SPLITS:
            if self.num_sequences(split) < 0:
                raise ValueError(f"{split}_sequences must be >= 0")
        if self.image_size is not None:
            get_rig(self.rig, self.image_size, self.channels)  # validates rig name, size and channels
        else:
            rig_name(self.rig)  # the rig at its size is checked once the config has one (the model's)
        get_mount(self.headset_b_mount)
        get_style(self.domain)

    def _repertoire(self) -> tuple[str, ...]:
        if self.motion_kinds == "classic":
            return ACTIVITIES
        if self.motion_kinds == "wide":
            return all_kinds()
        return tuple(k.strip() for k in self.motion_kinds.split(",") if k.strip())

    def kinds_of(self, split: str) -> tuple[str, ...] | None:
        """The motion kinds of ``split``'s sequences; None = the classic default (bit-identical to before)."""
        if split == "held_out":
            return self.held_out_kinds
        if self.motion_kinds == "classic" and not self.held_out_kinds:
            return None
        return tuple(k for k in self._repertoire() if k not in self.held_out_kinds)

    def num_sequences(self, split: str) -> int:
        """Number of sequences of a split."""
        _check_split(split)
        return int(getattr(self, f"{split}_sequences"))

    def rig_name(self, split: str) -> str:
        return HEADSET_B_RIG if split.startswith("headset_b") else self.rig

    def mount_name(self, split: str) -> str:
        """The :func:`~epfv2_zoo.data.synthetic.rigs.get_mount` name of the headset worn in ``split``."""
        return self.headset_b_mount if split.startswith("headset_b") else self.rig

    def domain_of(self, split: str) -> str:
        return "shifted" if split == "shifted" else self.domain


def single_split_config(split: str, sequences: int, frames: int, image_size: tuple[int, int],
                        rig: str = EGOBODY3M_LIKE_RIG, seed: int = 0, channels: int = 1,
                        cache: bool = False) -> SyntheticConfig:
    """A :class:`SyntheticConfig` with ``sequences`` sequences of ``frames`` frames in ``split`` and none in the other
    splits; one clip per sequence (``clip_len = stride = frames``)."""
    _check_split(split)
    if sequences < 1 or frames < 1:
        raise ValueError(f"sequences and frames must be >= 1, got {sequences} sequences of {frames} frames")
    counts = {f"{s}_sequences": (sequences if s == split else 0) for s in SPLITS}
    return SyntheticConfig(image_size=tuple(image_size), clip_len=frames, stride=frames, sequence_length=frames,
                           rig=rig, seed=seed, channels=channels, cache=cache, **counts)


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; known: {list(SPLITS)}")


def sequence_seeds(cfg: SyntheticConfig, split: str, index: int) -> tuple[int, int, int]:
    """``(subject seed, motion seed, scene seed)`` of sequence ``index`` of ``split`` (63-bit integers)."""
    _check_split(split)
    state = np.random.SeedSequence([cfg.seed, _SPLIT_CODE[split], index]).generate_state(3, dtype=np.uint64)
    return tuple(int(s >> np.uint64(1)) for s in state)  # type: ignore[return-value]


def slice_time(batch: EgoBatch, start: int, stop: int) -> EgoBatch:
    """Frames ``start:stop`` of every time-indexed field of ``batch``."""
    values = {name: getattr(batch, name)[:, start:stop] for name in _TIME_FIELDS if getattr(batch, name) is not None}
    return dataclasses.replace(batch, **values)


class SyntheticEgoDataset(Dataset):
    """Clips of one split (see the module docstring); ``dataset[i]`` is an :class:`EgoBatch` with B = 1.

    Use ``torch.utils.data.DataLoader(dataset, batch_size=..., collate_fn=collate_batches)``.
    """

    def __init__(self, cfg: SyntheticConfig, split: str) -> None:
        _check_split(split)
        self.cfg = cfg
        self.split = split
        self.rig = get_rig(cfg.rig_name(split), required_image_size(cfg), cfg.channels)
        self.mount = get_mount(cfg.mount_name(split))
        self.style = get_style(cfg.domain_of(split))
        n = cfg.num_sequences(split)
        starts = range(0, cfg.sequence_length - cfg.clip_len + 1, cfg.stride)
        self.clips = [(s, t) for s in range(n) for t in starts]
        self._motions: dict[int, tuple[Subject, Motion]] = {}
        self._sequences: dict[int, EgoBatch] = {}

    def __len__(self) -> int:
        return len(self.clips)

    @property
    def num_sequences(self) -> int:
        return self.cfg.num_sequences(self.split)

    def sequence_id(self, index: int) -> str:
        return f"synthetic/{self.split}/{index:04d}"

    def _motion(self, index: int) -> tuple[Subject, Motion]:
        """The subject and motion of sequence ``index`` (cached; private: it holds the labels)."""
        if index not in self._motions:
            subject_seed, motion_seed, _ = sequence_seeds(self.cfg, self.split, index)
            subject = sample_subject(subject_seed)
            rng = np.random.default_rng([motion_seed, 11])
            if self._from_files() and rng.uniform() < self.cfg.motion_ratio:
                library = motion_library(self.cfg.motion_dir, self.cfg.amc_fps)
                motion = library.motion(rng, subject, self.cfg.sequence_length)
            else:
                motion = generate_motion(motion_seed, self.cfg.sequence_length, subject,
                                         activities=self.cfg.kinds_of(self.split),
                                         layers=LayerConfig() if self.cfg.limb_layers else None)
            self._motions[index] = (subject, motion)
        return self._motions[index]

    def _from_files(self) -> bool:
        return self.cfg.motion_dir is not None and self.cfg.motion_ratio > 0 and self.split in self.cfg.motion_splits

    def _render(self, index: int, start: int, stop: int) -> EgoBatch:
        subject, motion = self._motion(index)
        _, _, scene_seed = sequence_seeds(self.cfg, self.split, index)
        batch = render_motion(
            motion.joints_world[start:stop], rig=self.rig, seed=scene_seed,
            world_from_head=motion.world_from_head[start:stop], subject=subject,
            scene=sample_scene(scene_seed, self.style), sequence_id=self.sequence_id(index),
            frame_indices=torch.arange(start, stop), mount=self.mount,
        )
        return dataclasses.replace(batch, images=_quantize(batch.images))

    def clip_joints_headset(self, i: int) -> torch.Tensor:
        """``(T, J, 3)`` ground-truth joints of clip ``i`` in the headset frame (m), computed from the motion alone
        (nothing is rendered): what ``self[i].joints_headset[0]`` holds, for label-only statistics (mean pose).
        Not available for the ``unlabeled`` split."""
        if self.split == "unlabeled":
            raise ValueError("the unlabeled split exposes no labels")
        seq, start = self.clips[i]
        _, motion = self._motion(seq)
        stop = start + self.cfg.clip_len
        world_from_headset = headset_pose(motion.world_from_head[start:stop].float(), self.mount)
        return apply_transform(invert_transform(world_from_headset), motion.joints_world[start:stop].float())

    def sequence(self, index: int) -> EgoBatch:
        """The whole sequence ``index`` (B = 1, T = sequence_length); without labels in ``unlabeled``."""
        if not 0 <= index < self.num_sequences:
            raise IndexError(f"sequence {index} out of range for split {self.split!r} ({self.num_sequences})")
        if self.cfg.cache:
            if index not in self._sequences:
                batch = self._render(index, 0, self.cfg.sequence_length)
                self._sequences[index] = dataclasses.replace(batch, images=_to_uint8(batch.images))
            cached = self._sequences[index]
            full = dataclasses.replace(cached, images=cached.images.float() / 255.0)
        else:
            full = self._render(index, 0, self.cfg.sequence_length)
        return full.without_labels() if self.split == "unlabeled" else full

    def __getitem__(self, i: int) -> EgoBatch:
        if not -len(self) <= i < len(self):
            raise IndexError(f"clip {i} out of range ({len(self)} clips in split {self.split!r})")
        seq, start = self.clips[i]
        stop = start + self.cfg.clip_len
        if self.cfg.cache:
            if seq not in self._sequences:
                self.sequence(seq)
            cached = slice_time(self._sequences[seq], start, stop)
            clip = dataclasses.replace(cached, images=cached.images.float() / 255.0)
        else:
            clip = self._render(seq, start, stop)
        return clip.without_labels() if self.split == "unlabeled" else clip


def _to_uint8(images: torch.Tensor) -> torch.Tensor:
    return (images * 255.0).round().clamp(0, 255).to(torch.uint8)


def _quantize(images: torch.Tensor) -> torch.Tensor:
    """Images in [0, 1] rounded to the 8-bit grid (what the cache stores)."""
    return _to_uint8(images).float() / 255.0
