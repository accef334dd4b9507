"""Shared test fixtures: deterministic seeds, the real EgoBody3M sample from ../shared when present, and the tiny
model / checkpoint / facts-file builders the hub tests share (session fixtures returning functions, so module-scoped
fixtures can use them too)."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import sys
from pathlib import Path

import pytest
import torch
from PIL import Image

from epfv2_zoo.body import EGO4VIEW_SKELETON
from epfv2_zoo.data.ego4view import CAMERA_NAMES
from epfv2_zoo.geometry.rig import EXAMPLE_RIG_PATH, Rig
from epfv2_zoo.hub import records as R
from epfv2_zoo.models.registry import create_model

os.environ.setdefault("HF_HUB_OFFLINE", "1")

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DIR = Path(os.environ.get("EPFV2_SHARED_DIR", REPO_ROOT.parent / "shared"))
SAMPLE_SEQ_DIR = SHARED_DIR / "data" / "egobody3m_sample" / "603778748449547"
SPLITS_FILE = SHARED_DIR / "data" / "egobody3m_splits.json"


def load_benchmark(name: str):
    """``benchmarks/<name>.py`` as a module (the scripts are not a package), loaded once per test process and
    registered in ``sys.modules`` first: a script's dataclasses look their module up there."""
    key = f"benchmarks_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, REPO_ROOT / "benchmarks" / f"{name}.py")
        sys.modules[key] = module = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[key]
            raise
    return sys.modules[key]


@pytest.fixture(scope="session")
def benchmark_script():
    """:func:`load_benchmark`: ``benchmark_script("mean_pose")`` is ``benchmarks/mean_pose.py`` as a module."""
    return load_benchmark


@pytest.fixture(autouse=True)
def _seed() -> None:
    torch.manual_seed(0)


@pytest.fixture
def egobody3m_sample_dir() -> Path:
    """The real EgoBody3M sample sequence (20 frames of metadata); skips when ../shared is absent."""
    if not SAMPLE_SEQ_DIR.is_dir():
        pytest.skip(f"EgoBody3M sample not found at {SAMPLE_SEQ_DIR}")
    return SAMPLE_SEQ_DIR


@pytest.fixture(scope="session")
def egobody3m_sample_dir_session() -> Path:
    """:func:`egobody3m_sample_dir` for module- and session-scoped fixtures (e.g. one calibration shared by tests)."""
    if not SAMPLE_SEQ_DIR.is_dir():
        pytest.skip(f"EgoBody3M sample not found at {SAMPLE_SEQ_DIR}")
    return SAMPLE_SEQ_DIR


@pytest.fixture
def egobody3m_splits_file() -> Path:
    if not SPLITS_FILE.is_file():
        pytest.skip(f"EgoBody3M split lists not found at {SPLITS_FILE}")
    return SPLITS_FILE


def _tiny_model_and_rig():
    torch.manual_seed(0)
    model = create_model("epfv2-tiny").eval()
    return model, Rig.load(EXAMPLE_RIG_PATH).resized(80, 64)


def _write_checkpoint(path: Path, model, rig, metrics=None, teacher=None, recipe="tiny") -> Path:
    """A checkpoint in the training layer's format (student under 'model.', optional 'teacher.' keys)."""
    state = {f"model.{k}": v for k, v in model.state_dict().items()}
    if teacher is not None:
        state.update({f"teacher.{k}": v for k, v in teacher.state_dict().items()})
    torch.save({"state_dict": state, "epfv2": {"model_config": model.cfg.to_dict(), "rig": rig.to_dict(),
                                              "metrics": metrics or {}, "recipe": recipe}}, path)
    return path


def _facts(name, repo_id, status="published", revision=None, files=None) -> dict:
    """A facts-file mapping for an epfv2-tiny weight (the planned epfv2-r50 record's texts)."""
    base = R.read_facts_file(R.PLANNED_DIR / "epfv2-r50.synth.yaml")
    data = {k: getattr(base, k) for k in R._FACT_KEYS}
    data.update(name=name, architecture="epfv2-tiny", repo_id=repo_id, status=status, revision=revision,
                files=files or {f: None for f in R.REPO_FILES}, datasets=[], rig="example_two_camera_headset",
                reproduce=list(base.reproduce))
    return data


@pytest.fixture(scope="session")
def tiny_model_and_rig():
    """``() -> (epfv2-tiny in eval mode, seeded; the example rig at 80x64)``."""
    return _tiny_model_and_rig


@pytest.fixture(scope="session")
def write_checkpoint():
    """``(path, model, rig, metrics=None, teacher=None, recipe="tiny") -> path``: a training-format checkpoint."""
    return _write_checkpoint


def _write_stage1_checkpoint(path: Path, image_size: tuple[int, int] = (64, 80)) -> Path:
    import lightning as L
    from torch.utils.data import DataLoader

    from epfv2_zoo.data.batch import collate_batches
    from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
    from epfv2_zoo.train.heatmap import HeatmapPretrain

    data = SyntheticEgoDataset(SyntheticConfig(image_size=image_size, clip_len=1, sequence_length=2,
                                               train_sequences=1, val_sequences=0, test_sequences=0), "train")
    module = HeatmapPretrain("epfv2-tiny", overrides={"image_size": list(image_size)}, head_channels=8)
    trainer = L.Trainer(max_steps=1, accelerator="cpu", logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(module, DataLoader([collate_batches([data[0]])], batch_size=None))
    trainer.save_checkpoint(path)
    return path


@pytest.fixture(scope="session")
def write_stage1_checkpoint():
    """``(path, image_size=(64, 80)) -> path``: a HeatmapPretrain (stage 1) checkpoint of epfv2-tiny after one step."""
    return _write_stage1_checkpoint


@pytest.fixture(scope="session")
def facts():
    """``(name, repo_id, status="published", revision=None, files=None) -> dict``: a facts-file mapping."""
    return _facts


#: The synthetic config of tests/fixtures/smoke_data.yaml (6 train clips of 4 frames at 64x96), as shard sources use it.
SMOKE_SYNTHETIC = dict(image_size=(64, 96), clip_len=4, stride=4, sequence_length=12, train_sequences=2,
                       val_sequences=1, test_sequences=1, unlabeled_sequences=1, shifted_sequences=1,
                       headset_b_train_sequences=1, headset_b_test_sequences=1)


@pytest.fixture(scope="session")
def smoke_shards(tmp_path_factory):
    """``split -> (ShardSource, shard folder)``: the smoke config's synthetic split written once per session."""
    from epfv2_zoo.data.shards import ShardSource, prepare_shards
    from epfv2_zoo.data.synthetic import SyntheticConfig

    made: dict[str, tuple] = {}

    def make(split: str = "train"):
        if split not in made:
            source = ShardSource("synthetic", SyntheticConfig(**SMOKE_SYNTHETIC), split=split)
            out = tmp_path_factory.mktemp(f"shards_{split}")
            prepare_shards(source, out, num_workers=1, progress=False, command=["test"])
            made[split] = (source, out)
        return made[split]

    return make


# ------------------------------------------------------------------------------------------------ Ego4View-Syn fixture
#: An Ego4View-Syn folder in the dataset's layout: 2 characters x 1 sequence x 3 frames, tiny JPEGs, one colour per
#: camera, and a tiny OCamCalib calibration (EgoRear's JSON keys), equidistant-like: rho = 18 (theta + pi/2).
EGO4VIEW_SIZE = 64
EGO4VIEW_W2C = [18.0 * math.pi / 2, 18.0, 0.5]
EGO4VIEW_CENTER = [31.6, 32.3]
EGO4VIEW_COLORS = {"camera_front_left": (255, 0, 0), "camera_front_right": (0, 255, 0),
                   "camera_back_left": (0, 0, 255), "camera_back_right": (255, 255, 0)}


def _ego4view_joints(seed: int) -> torch.Tensor:
    """Device-relative joints (cm, OpenCV axes): below the device (y down > 0), mostly in front (z > 0)."""
    g = torch.Generator().manual_seed(seed)
    return torch.stack([torch.rand(16, generator=g) * 60 - 30, torch.rand(16, generator=g) * 120 + 10,
                        torch.rand(16, generator=g) * 80 - 35], dim=-1).double()


def _write_ego4view(root: Path) -> dict[tuple[str, str], torch.Tensor]:
    calib = root / "calib"
    calib.mkdir(parents=True)
    for name in CAMERA_NAMES:
        (calib / f"{name}.json").write_text(json.dumps({
            "name": f"{name}_scaramuzza", "size": [EGO4VIEW_SIZE, EGO4VIEW_SIZE], "imageCircleRadius": 32,
            "image_center": EGO4VIEW_CENTER, "polynomialC2W": [-18.0, 0.0, 0.001], "polynomialW2C": EGO4VIEW_W2C,
            "affine": [0.9998, -0.0002, 0.0001]}))
    truth = {}
    for c, character in enumerate(["rp_alice_posed_001", "rp_bob_posed_002"]):
        seq = root / character / "1001"
        (seq / "json_smplx_gendered").mkdir(parents=True)
        for name in CAMERA_NAMES:
            (seq / "fisheye_rgb" / name).mkdir(parents=True)
        for f in range(3):
            frame = f"{f:06d}"
            pts = _ego4view_joints(10 * c + f)
            truth[(character, frame)] = pts
            data = {"global_trans_blender": [0, 0, 0], "global_rot_blender": [0, 0, 0], "smplx_params": {},
                    "joints": {n: {"trans_blender": [0, 0, 0], "device_pts3d": pts[j].tolist()}
                               for j, n in enumerate(EGO4VIEW_SKELETON.joint_names)}}
            (seq / "json_smplx_gendered" / f"{frame}.json").write_text(json.dumps(data))
            for name in CAMERA_NAMES:
                image = Image.new("RGB", (EGO4VIEW_SIZE, EGO4VIEW_SIZE), EGO4VIEW_COLORS[name])
                image.save(seq / "fisheye_rgb" / name / f"{frame}.jpg")
    (root / "train.txt").write_text("rp_alice_posed_001\nrp_bob_posed_002\n")
    (root / "test.txt").write_text("rp_bob_posed_002\n")
    return truth


@pytest.fixture(scope="session")
def ego4view_spec():
    """The Ego4View-Syn fixture's facts: image ``size`` px, OCamCalib ``w2c`` and ``center``, ``colors`` per camera."""
    from types import SimpleNamespace

    return SimpleNamespace(size=EGO4VIEW_SIZE, w2c=EGO4VIEW_W2C, center=EGO4VIEW_CENTER, colors=EGO4VIEW_COLORS)


@pytest.fixture
def ego4view_root(tmp_path: Path) -> tuple[Path, dict]:
    """``(root, {(character, frame): device-relative joints (16, 3) cm})`` of the Ego4View-Syn fixture."""
    return tmp_path, _write_ego4view(tmp_path)
