"""The ``epfv2`` console script: top-level help lists every command without importing any of them."""

from __future__ import annotations

import subprocess
import sys

import pytest

from epfv2_zoo.cli import UsageError, ZOO_COMMANDS, build_parser, main


def test_help_imports_no_command_module():
    code = ("import sys; from epfv2_zoo.cli import build_parser; h = build_parser().format_help(); "
            "print(sorted(m for m in sys.modules if m.startswith('epfv2_zoo.commands.') or m == 'lightning')); "
            "print(h)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.splitlines()[0] == "[]"
    for name in ZOO_COMMANDS:
        assert name in out


def test_the_selected_command_gets_its_arguments(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["info", "--help"])
    assert exc.value.code == 0
    assert "--no-flops" in capsys.readouterr().out  # info's own arguments
    args = build_parser("bench").parse_args(["bench", "latency"])
    assert callable(args._run)
    with pytest.raises(UsageError):  # an unselected command has no arguments of its own
        build_parser("info").parse_args(["bench", "latency"])


def test_an_old_flag_spelling_works_with_a_one_line_notice(capsys):
    args = build_parser("demo").parse_args(["demo", "--name", "epfv2-mnv4s"])
    assert args.model == "epfv2-mnv4s"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--name is deprecated" in err and "use --model" in err
    assert build_parser("demo").parse_args(["demo", "--model", "epfv2-mnv4s"]).model == "epfv2-mnv4s"


def test_version_and_python_m(capsys):
    from epfv2_zoo import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"epfv2_zoo {__version__}"
    out = subprocess.run([sys.executable, "-m", "epfv2_zoo", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"epfv2_zoo {__version__}"


#: Old spellings -> (the new flag's dest, the value it gets, the old spelling the notice names).
OLD_SPELLINGS = [
    (["evaluate", "epfv2-small.synth"], "model", "epfv2-small.synth", "the positional WEIGHTS"),
    (["evaluate", "--model", "m", "--no-progress"], "quiet", True, "--no-progress"),
    (["export", "epfv2-tiny", "--out", "x.onnx"], "model", "epfv2-tiny", "the positional NAME_OR_PATH"),
    (["export", "--model", "m", "--out", "x.onnx", "--height", "96"], "image_size", [96, None], "--height"),
    (["info", "epfv2-r18"], "model", "epfv2-r18", "the positional NAME"),
    (["info", "--model", "m", "--width", "128"], "image_size", [None, 128], "--width"),
    (["viz", "--model", "m", "--out", "o", "--gif"], "video", "gif", "--gif"),
    (["viz", "--model", "m", "--out", "o", "--split", "validation"], "split", "val", "--split validation"),
    (["synth", "--out", "o", "--split", "validation"], "split", "val", "--split validation"),
    (["prepare", "egobody3m", "r", "--rig", "r.json", "--split", "validation", "--image-size", "8", "8", "--out", "o"],
     "split", "val", "--split validation"),
    (["calibrate", "egobody3m", "s", "--out", "r.json", "--model", "pinhole"], "camera_model", "pinhole", "--model"),
]


@pytest.mark.parametrize("argv, dest, value, old", OLD_SPELLINGS, ids=[f"{a[0]} {o}" for a, _, _, o in OLD_SPELLINGS])
def test_every_old_spelling_works_with_a_one_line_notice(argv, dest, value, old, capsys):
    assert getattr(build_parser(argv[0]).parse_args(argv), dest) == value
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{old} is deprecated" in err, err


def test_the_model_given_twice_is_a_usage_error(capsys):
    for argv in (["evaluate", "a", "--model", "b"], ["evaluate", "--model", "b", "a"]):
        with pytest.raises(UsageError, match="the model is given twice"):
            build_parser("evaluate").parse_args(argv)
    assert main(["evaluate", "a", "--model", "a", "--device", "tpu"]) == 2  # the same one twice is fine
    assert "--device must be auto, cpu, cuda or cuda:N" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["evaluate", "export"])
def test_a_command_without_its_model_says_what_model_takes(command, tmp_path, capsys):
    argv = [command] + (["--out", str(tmp_path / "x.onnx")] if command == "export" else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--model is required: a" in err and "Traceback" not in err


def test_image_size_fills_what_the_old_flags_leave_unset():
    from epfv2_zoo.commands.flags import image_size

    args = build_parser("info").parse_args(["info", "--model", "m", "--width", "128"])
    assert image_size(args, (256, 320)) == (256, 128)
    args = build_parser("info").parse_args(["info", "--model", "m", "--image-size", "64", "96"])
    assert image_size(args, (256, 320)) == (64, 96)
    args.image_size = [0, 96]
    with pytest.raises(ValueError, match="two positive numbers of pixels"):
        image_size(args, (256, 320))


#: The grammar every zoo command speaks: the flags each must show in its --help.
GRAMMAR = {"demo": ("--model NAME", "--device", "--quiet"), "evaluate": ("--model NAME", "--device", "--quiet"),
           "track": ("--model NAME", "--device", "--quiet"),
           "viz": ("--model NAME", "--device", "--quiet", "--video"),
           "export": ("--model NAME", "--device", "--quiet", "--image-size H W"),
           "info": ("--model NAME", "--device", "--quiet", "--image-size H W", "--recipes"),
           "synth": ("--image-size H W", "--quiet", "--split"), "calibrate": ("--camera-model", "--quiet"),
           "publish": ("--quiet", "no --device")}


@pytest.mark.parametrize("command", sorted(GRAMMAR))
def test_every_command_speaks_the_grammar(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for flag in GRAMMAR[command]:
        assert flag in text, flag
    for old in ("--no-progress", "--height", "--width", "--gif ", "validation", "NAME_OR_PATH", "WEIGHTS "):
        assert f"{old}" not in text.split("options:")[0], old  # the old spellings stay out of the usage line


def test_fit_help_says_config_takes_a_recipe_name(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fit", "--help"])
    assert exc.value.code == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("epfv2 fit: --config takes a packaged recipe's name") and "or a YAML file" in first


def test_prepare_reads_the_lists_validation_entry_for_val():
    from epfv2_zoo.commands.prepare import _listed

    assert [_listed(s) for s in ("train", "val", "test")] == ["train", "validation", "test"]


def test_info_recipes_lists_every_recipe_with_its_first_comment_line(capsys):
    from epfv2_zoo.recipes import list_overlays, list_recipes, recipe_path

    assert main(["info", "--recipes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for name in list_recipes() + list_overlays():
        first = next(line for line in recipe_path(name).read_text().splitlines() if line.strip())
        assert first.startswith("#"), name  # every recipe says what it is for
        assert [line.split(None, 1) for line in lines if line.split(None, 1)[:1] == [name]] == [
            [name, first.lstrip("# ").strip()]], name


def test_purpose_is_empty_for_a_file_without_a_leading_comment(tmp_path):
    from epfv2_zoo.commands.info import purpose

    (tmp_path / "a.yaml").write_text("\n# Trains a.\n# more\nmodel: {}\n")
    (tmp_path / "b.yaml").write_text("model: {}  # not a purpose\n")
    assert purpose(tmp_path / "a.yaml") == "Trains a." and purpose(tmp_path / "b.yaml") == ""


def test_export_takes_the_image_size_in_pixels(tmp_path, capsys):
    out = tmp_path / "tiny.onnx"
    assert main(["export", "--model", "epfv2-tiny", "--out", str(out), "--mode", "clip", "--frames", "2",
                 "--random-weights", "--no-check", "--image-size", "32", "48"]) == 0
    assert "views of 32x48" in capsys.readouterr().out


def test_info_of_a_weight_name_describes_what_its_record_builds(capsys):
    """`epfv2 info --model epfv2-mnv4s.synth` is the weights' network (128x160, the kpt head), not the paper-size
    architecture that the bare `epfv2-mnv4s` prints."""
    assert main(["info", "--model", "epfv2-mnv4s.synth", "--no-flops"]) == 0
    weights = capsys.readouterr().out.splitlines()[0]
    assert main(["info", "--model", "epfv2-mnv4s", "--no-flops"]) == 0
    architecture = capsys.readouterr().out.splitlines()[0]
    assert "4 views of 128x160" in weights and "refine head 'kpt'" in weights and "temporal w=8" in weights
    assert "4 views of 256x320" in architecture and "refine head 'param'" in architecture
    assert main(["info", "--model", "epfv2-mnv4s.nope"]) == 2
    assert "unknown model or weight name 'epfv2-mnv4s.nope'" in capsys.readouterr().err
