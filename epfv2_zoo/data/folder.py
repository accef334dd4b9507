"""Unlabeled data for auto-labeling (ALS): any dataset with its labels dropped, and plain folders of frames.

Also the error policy shared by the readers of this package (:class:`SkippingDataset`): ``on_error="raise"``
raises ``ValueError`` naming the bad file; ``"skip"`` logs it and serves the next good item instead.

Folder layout read by :class:`FrameFolderDataset` (default pattern ``{frame}_cam{view}.jpg``)::

    <root>/<seq>/<frame>_cam0.jpg ... <frame>_cam{V-1}.jpg

Frames of a sequence are ordered by name (numerically when every name is a number) and treated as
consecutive. Views follow the rig file's camera order. Optional poses file (JSON, metres, headset -> world,
the zoo's frames)::

    {"<seq>": {"<frame>": [[...4x4 world_from_headset...]], ...}, ...}

Samples are :class:`EgoBatch` es with ``B = 1``, no labels, ``world_from_headset (1, T, 4, 4)`` when a poses
file is given (else ``None``), ``frame_valid`` all True and ``frame_indices`` the frame numbers (their
position in the sequence when names are not numbers).
"""

from __future__ import annotations

import json
import logging
import re
from abc import abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import torch
from torch.utils.data import Dataset

from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.data.image_io import FitMode, fit_image, fit_rig, read_image
from epfv2_zoo.data.input_size import as_size, required_image_size
from epfv2_zoo.geometry.rig import Rig
from epfv2_zoo.geometry.transforms import check_rigid

log = logging.getLogger(__name__)
OnError = Literal["raise", "skip"]


class SkippingDataset(Dataset):
    """Base of the readers: ``__getitem__`` with the ``on_error`` policy (module docstring).

    Subclasses call :meth:`_init_policy` first, :meth:`_fail` for problems found while indexing, and
    implement :meth:`__len__` and :meth:`_load` (raising ``ValueError`` naming the file on bad input).
    ``skipped`` lists the messages of everything skipped so far.
    """

    def _init_policy(self, on_error: OnError) -> None:
        if on_error not in ("raise", "skip"):
            raise ValueError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
        self.on_error = on_error
        self.skipped: list[str] = []
        self._bad: set[int] = set()

    def _fail(self, message: str) -> None:
        """Raise ``ValueError(message)``, or log and record it when skipping."""
        if self.on_error == "raise":
            raise ValueError(message)
        log.warning("%s: skipping: %s", type(self).__name__, message)
        self.skipped.append(message)

    @abstractmethod
    def __len__(self) -> int: ...

    @abstractmethod
    def _load(self, index: int) -> EgoBatch: ...

    def load(self, index: int) -> EgoBatch:
        """Item ``index`` exactly, without the skip policy: bad input raises ``ValueError`` naming the file (what a
        writer needs, which must neither serve another item in its place nor hide the problem)."""
        return self._load(index)

    def __getitem__(self, index: int) -> EgoBatch:
        n = len(self)
        if not 0 <= index < n:
            raise IndexError(f"index {index} out of range [0, {n})")
        for attempt in range(n):
            i = (index + attempt) % n
            if i in self._bad:
                continue
            try:
                return self._load(i)
            except ValueError as e:
                if self.on_error == "raise":
                    raise
                self._bad.add(i)
                self._fail(str(e))
        raise ValueError(f"{type(self).__name__}: every item failed to load; see the logged skips")


class UnlabeledView(Dataset):
    """``dataset[i].without_labels()``: the same inputs (images, rig, headset pose) with every label removed."""

    def __init__(self, dataset: Dataset) -> None:
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)  # type: ignore[arg-type]

    def __getitem__(self, index: int) -> EgoBatch:
        return self.dataset[index].without_labels()


@dataclass
class FrameFolderConfig:
    """Attributes:
        root: folder of sequence folders.
        rig_file: the headset's rig (``.json`` / ``.yaml``), cameras at their native image sizes.
        pattern: image file name with ``{frame}`` and ``{view}`` placeholders.
        poses_file: optional JSON of ``world_from_headset`` per sequence and frame (module docstring).
        clip_len: frames per clip ``T``; stride: frames between clip starts (``None``: ``clip_len``).
        image_size: common input size ``(H, W)``: the model's (``None``, the default: the DataModule's, which
            ``epfv2 fit`` takes from the model; :mod:`epfv2_zoo.data.input_size`); resize_mode: ``"resize"`` or
            ``"pad"``.
        on_error: ``"raise"`` or ``"skip"`` (logged).
    """

    root: str
    rig_file: str
    pattern: str = "{frame}_cam{view}.jpg"
    poses_file: str | None = None
    clip_len: int = 1
    stride: int | None = None
    image_size: tuple[int, int] | None = None
    resize_mode: FitMode = "resize"
    on_error: OnError = "raise"

    def __post_init__(self) -> None:
        if "{frame}" not in self.pattern or "{view}" not in self.pattern:
            raise ValueError(f"pattern must contain {{frame}} and {{view}}, got {self.pattern!r}")
        if self.clip_len < 1 or (self.stride is not None and self.stride < 1):
            raise ValueError(f"clip_len and stride must be >= 1, got {self.clip_len}, {self.stride}")
        self.image_size = as_size(self.image_size)


def _pattern_regex(pattern: str, view: int) -> re.Pattern[str]:
    frame_at = pattern.index("{frame}")
    head, tail = pattern[:frame_at], pattern[frame_at + len("{frame}"):]
    esc = [re.escape(part).replace(re.escape("{view}"), str(view)) for part in (head, tail)]
    return re.compile(f"^{esc[0]}(?P<frame>.+?){esc[1]}$")


class FrameFolderDataset(SkippingDataset):
    """Unlabeled clips from a plain folder of multi-view frames (module docstring); ``B = 1`` samples."""

    def __init__(self, cfg: FrameFolderConfig) -> None:
        size = required_image_size(cfg)  # the model's input size; before any file is read
        self._init_policy(cfg.on_error)
        self.cfg = cfg
        self.root = Path(cfg.root)
        native = Rig.load(cfg.rig_file)
        self.native_rig = native
        self.plans, self.rig = fit_rig(native, size, cfg.resize_mode)
        self.poses = self._read_poses() if cfg.poses_file else None
        self.clips: list[tuple[str, tuple[str, ...], tuple[int, ...]]] = []
        self._index()

    def _read_poses(self) -> dict:
        path = Path(self.cfg.poses_file)  # type: ignore[arg-type]
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ValueError(f"cannot read poses file {path}: {e}") from None
        if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
            raise ValueError(f"{path}: expected {{sequence: {{frame: 4x4}}}}")
        return data

    def _index(self) -> None:
        stride = self.cfg.stride or self.cfg.clip_len
        regex = _pattern_regex(self.cfg.pattern, 0)
        if not self.root.is_dir():
            raise ValueError(f"missing frame folder {self.root}")
        for seq_dir in sorted(p for p in self.root.iterdir() if p.is_dir()):
            names = {p.name for p in seq_dir.iterdir()}
            frames = [m.group("frame") for m in map(regex.match, sorted(names)) if m]
            numeric = bool(frames) and all(f.isdigit() for f in frames)
            frames.sort(key=lambda f: (int(f), f) if numeric else (0, f))
            if len(frames) < self.cfg.clip_len:
                self._fail(f"sequence {seq_dir} has {len(frames)} frames, shorter than clip_len {self.cfg.clip_len}")
                continue
            for start in range(0, len(frames) - self.cfg.clip_len + 1, stride):
                clip = tuple(frames[start:start + self.cfg.clip_len])
                missing = [self._name(f, v) for f in clip for v in range(self.native_rig.num_views)
                           if self._name(f, v) not in names]
                if missing:
                    self._fail(f"missing image file {seq_dir / missing[0]}")
                    continue
                ids = tuple(int(f) if numeric else start + k for k, f in enumerate(clip))
                self.clips.append((seq_dir.name, clip, ids))

    def _name(self, frame: str, view: int) -> str:
        return self.cfg.pattern.format(frame=frame, view=view)

    def __len__(self) -> int:
        return len(self.clips)

    def _pose(self, seq: str, frame: str) -> torch.Tensor:
        where = f"{self.cfg.poses_file}: sequence {seq!r} frame {frame!r}"
        value = (self.poses or {}).get(seq, {}).get(frame)
        if value is None:
            raise ValueError(f"{where}: no pose")
        try:
            pose = torch.tensor(value, dtype=torch.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: not a 4x4 numeric array") from None
        check_rigid(pose, name=where)
        return pose

    def _load(self, index: int) -> EgoBatch:
        seq, clip, ids = self.clips[index]
        frames = []
        for f in clip:
            frames.append(torch.stack([
                fit_image(read_image(self.root / seq / self._name(f, v), self.native_rig.channels,
                                     (c.width, c.height)), plan)
                for v, (c, plan) in enumerate(zip(self.native_rig.cameras, self.plans))]))
        poses = None
        if self.poses is not None:
            poses = torch.stack([self._pose(seq, f) for f in clip]).float().unsqueeze(0)
        t = len(clip)
        return EgoBatch(images=torch.stack(frames).unsqueeze(0), rig=self.rig.to_batch(1), world_from_headset=poses,
                        frame_valid=torch.ones(1, t, dtype=torch.bool), sequence_ids=[seq],
                        frame_indices=torch.tensor([ids], dtype=torch.long))
