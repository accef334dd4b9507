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
