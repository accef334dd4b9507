"""One input size, stated once, on the model (issue 29): the DataModules take ``image_size`` (``epfv2 fit`` links the
model's to it), the dataset configs default to None ("the DataModule's"), a second size that differs and no size at
all are errors, and nothing sizes the data silently."""

from __future__ import annotations

from pathlib import Path

import pytest

from epfv2_zoo.data.ego4view import Ego4ViewConfig, Ego4ViewDataset
from epfv2_zoo.data.egobody3m import EgoBody3MConfig, EgoBody3MDataset
from epfv2_zoo.data.folder import FrameFolderConfig, FrameFolderDataset
from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
from epfv2_zoo.train.data import EgoBody3MALSDataModule, EgoBody3MDataModule, ShardDataModule, SyntheticDataModule

#: A few small clips of the synthetic rig, no size of their own.
SMALL = dict(clip_len=2, stride=2, sequence_length=4, train_sequences=1, val_sequences=1, test_sequences=1,
             unlabeled_sequences=0, shifted_sequences=0, headset_b_train_sequences=0, headset_b_test_sequences=0)


def _egobody3m(**kw) -> EgoBody3MConfig:
    return EgoBody3MConfig(root="no/such/root", rig_file="no/such/rig.json", sequences=["s"], **kw)


def test_the_dataset_configs_have_no_size_of_their_own():
    assert SyntheticConfig().image_size is None and _egobody3m().image_size is None
    assert Ego4ViewConfig(root="r", calibration_dir="c").image_size is None
    assert FrameFolderConfig(root="r", rig_file="x").image_size is None
    assert SyntheticConfig(image_size=[32, 48]).image_size == (32, 48)  # a stated size still works (older configs)


@pytest.mark.parametrize("build, name", [
    (lambda: SyntheticEgoDataset(SyntheticConfig(**SMALL), "train"), "SyntheticConfig"),
    (lambda: EgoBody3MDataset(_egobody3m()), "EgoBody3MConfig"),
    (lambda: Ego4ViewDataset(Ego4ViewConfig(root="r", calibration_dir="c")), "Ego4ViewConfig"),
    (lambda: FrameFolderDataset(FrameFolderConfig(root="r", rig_file="x")), "FrameFolderConfig"),
])
def test_a_dataset_built_without_a_size_says_to_give_the_models(build, name):
    # before any file is read: the roots and rig files above do not exist
    with pytest.raises(ValueError, match=rf"{name}\.image_size is None: give the model's input size, e\.g\. .*"
                                         r"create_model\(\.\.\.\)\.cfg\.image_size"):
        build()


def test_the_data_module_renders_at_its_image_size():
    dm = SyntheticDataModule(config=SyntheticConfig(**SMALL), image_size=(32, 48))
    assert dm.config.image_size == (32, 48)
    assert tuple(dm.dataset("train")[0].images.shape[-2:]) == (32, 48)
    assert all((c.height, c.width) == (32, 48) for c in dm.default_rig.cameras)
    # a config stating the same size (a recipe or checkpoint from before) is the same data
    same = SyntheticDataModule(config=SyntheticConfig(**SMALL, image_size=(32, 48)), image_size=(32, 48))
    assert same.config == dm.config
    # the DataModule without a size of its own takes the config's (a DataModule built by hand)
    assert SyntheticDataModule(config=SyntheticConfig(**SMALL, image_size=(32, 48))).config.image_size == (32, 48)


def test_a_second_size_that_differs_is_an_error_naming_both():
    message = r"\[64, 96\] differs from SyntheticDataModule's image_size \[32, 48\].*state the size once, on the model"
    with pytest.raises(ValueError, match=message):
        SyntheticDataModule(config=SyntheticConfig(**SMALL, image_size=(64, 96)), image_size=(32, 48))
    with pytest.raises(ValueError, match=r"EgoBody3MConfig\.image_size \[256, 256\] differs .* \[256, 320\]"):
        EgoBody3MDataModule(train=_egobody3m(image_size=(256, 256)), image_size=(256, 320))
    unlabeled = FrameFolderConfig(root="r", rig_file="x", image_size=(128, 160))
    with pytest.raises(ValueError, match=r"FrameFolderConfig\.image_size \[128, 160\] differs .* \[256, 320\]"):
        EgoBody3MALSDataModule(unlabeled=unlabeled, train=_egobody3m(), image_size=(256, 320))


def test_no_size_at_all_is_an_error_saying_what_to_set():
    dm = SyntheticDataModule(config=SyntheticConfig(**SMALL))
    with pytest.raises(ValueError, match=r"SyntheticDataModule has no input size: neither its image_size nor "
                                         r"SyntheticConfig\.image_size is set.*model\.init_args\.overrides\.image_size"):
        dm.dataset("train")
    with pytest.raises(ValueError, match=r"EgoBody3MDataModule has no input size"):
        EgoBody3MDataModule(train=_egobody3m()).dataset("train")


def test_none_means_the_size_of_the_model_the_trainer_runs():
    """Without the CLI's link (a plain LightningCLI, ``trainer.fit(model, dm)``) the DataModule takes the size of the
    LightningModule its trainer runs; tests/test_recipe_layout.py runs a composed recipe so."""
    from types import SimpleNamespace

    from epfv2_zoo.train.data import model_image_size

    dm = SyntheticDataModule(config=SyntheticConfig(**SMALL))
    assert model_image_size(dm) is None  # attached to no trainer
    dm.trainer = SimpleNamespace(lightning_module=SimpleNamespace(image_size=(32, 48)))
    assert model_image_size(dm) == (32, 48)
    assert tuple(dm.dataset("train")[0].images.shape[-2:]) == (32, 48)
    stated = SyntheticDataModule(config=SyntheticConfig(**SMALL, image_size=(64, 96)))
    stated.trainer = dm.trainer
    with pytest.raises(ValueError, match=r"\[64, 96\] differs from SyntheticDataModule's image_size \[32, 48\]"):
        stated.dataset("train")


def test_every_stage_and_the_unlabeled_folder_take_the_modules_size():
    dm = EgoBody3MALSDataModule(unlabeled=FrameFolderConfig(root="r", rig_file="x"), train=_egobody3m(),
                                val=_egobody3m(image_size=(256, 320)), image_size=(256, 320))
    assert dm.configs["train"].image_size == dm.configs["val"].image_size == (256, 320)
    assert dm.configs["test"] is None and dm.unlabeled_config.image_size == (256, 320)


def test_shards_written_at_another_size_are_refused(smoke_shards):
    _, out = smoke_shards("train")  # written at 64x96
    assert len(ShardDataModule(train=str(out), image_size=(64, 96)).dataset("train")) == 6
    assert len(ShardDataModule(train=str(out)).dataset("train")) == 6  # no size given: nothing to check
    with pytest.raises(ValueError, match=r"hold views of \[64, 96\], the model takes \[32, 48\].*--image-size 32 48"):
        ShardDataModule(train=str(out), image_size=(32, 48)).dataset("train")


# ------------------------------------------------------------------------------------------------- the CLI link
def _cli(*args: str):
    from epfv2_zoo.train.cli import lightning_cli

    return lightning_cli([*args, "--trainer.logger", "false", "--trainer.enable_progress_bar", "false"], run=False)


def test_the_cli_gives_the_data_the_models_size():
    cli = _cli("--config", "synthetic_tiny")  # states its size once, on the model (64x96)
    assert cli.model.image_size == cli.datamodule.image_size == (64, 96)
    assert tuple(cli.datamodule.dataset("train")[0].images.shape[-2:]) == (64, 96)
    # another model size reaches the data: the recipe's data states none
    other = _cli("--config", "synthetic_tiny", "--model.init_args.overrides", '{"num_views": 4, "image_size": [32, 48]}')
    assert other.model.image_size == (32, 48)
    assert tuple(other.datamodule.dataset("train")[0].images.shape[-2:]) == (32, 48)


def test_the_cli_link_covers_the_heatmap_module_the_presets_size_and_shards():
    heatmap = _cli("--config", "synthetic_heatmap")  # HeatmapPretrain, the epfv2-small preset's own 64x96
    assert heatmap.model.image_size == heatmap.datamodule.image_size == heatmap.datamodule.config.image_size == (64, 96)
    real = _cli("--config", "egobody3m_r18")  # the preset's 256x320; the data section states no size
    assert all(real.datamodule.configs[s].image_size == (256, 320) for s in ("train", "val", "test"))
    shards = _cli("--config", "egobody3m_r18", "--config", "overlays/shards_egobody3m")
    assert isinstance(shards.datamodule, ShardDataModule) and shards.datamodule.image_size == (256, 320)


def test_a_data_config_stating_another_size_fails_at_instantiation():
    with pytest.raises(ValueError, match=r"differs from SyntheticDataModule's image_size \[64, 96\]"):
        _cli("--config", "synthetic_tiny", "--data.init_args.config.image_size", "[32, 48]")


def test_a_datamodule_without_image_size_still_works(tmp_path: Path, monkeypatch):
    (tmp_path / "user_data.py").write_text(
        "import lightning as L\n\n\nclass PlainData(L.LightningDataModule):\n"
        "    def __init__(self, batch_size: int = 2) -> None:\n        super().__init__()\n"
        "        self.batch_size = batch_size\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    cli = _cli("--config", "synthetic_tiny", "--data", "user_data.PlainData")
    assert type(cli.datamodule).__name__ == "PlainData" and cli.model.image_size == (64, 96)
