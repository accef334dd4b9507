"""benchmarks/plot_results.py: the tables of a page (pipe and printed text tables), their numbers, the PNG, and the
errors for a missing table, an unknown or non-numeric column."""

from __future__ import annotations

import pytest

PNG = b"\x89PNG\r\n\x1a\n"

PAGE = """# A page

| model | runs | MPJPE | wrists |
|---|---|---|---|
| zero-shot (no training) | 1 | 9.41 | 19.62 |
| **fine-tuned** | 3 | **8.39 ± 0.04** | 18.31 ± 0.37 |
| mean pose | - | 21.82 | - |

```bash
epfv2 fit --config a      # not a table: a labelled block
epfv2 fit --config b      # second line
```

```
float32 GEMM peak: 90.5 GFLOP/s
Backbone  precision  ONNX CPU (ours / paper)
--------  ---------  -----------------------
R18       fp32       245.2 ms / 59.2 ms
          int8       135.6 ms / --

command  mean pose  step 50  100  150
curve a  20.69      21.73    21.30  stopped
curve b  19.86      22.04    19.87  20.34
```
"""


@pytest.fixture
def plot(benchmark_script):
    return benchmark_script("plot_results")


@pytest.fixture
def page(tmp_path):
    path = tmp_path / "page.md"
    path.write_text(PAGE, encoding="utf-8")
    return path


def test_reads_pipe_and_text_tables(page, plot):
    tables = plot.read_tables(page)
    assert [t.header for t in tables] == [["model", "runs", "MPJPE", "wrists"],
                                         ["Backbone", "precision", "ONNX CPU (ours / paper)"],
                                         ["command", "mean pose", "step 50", "100", "150"]]
    assert tables[1].rows == [["R18", "fp32", "245.2 ms / 59.2 ms"], ["", "int8", "135.6 ms / --"]]
    assert plot.cell_value("**8.39 ± 0.04**") == plot.Value("8.39", 8.39, 0.04)
    assert plot.cell_value("-") is None and plot.cell_value("stopped") is None

    chosen = plot.select(tables[0], ["zero-shot", "fine-tuned=tuned"], ["MPJPE", "wrists"])
    assert chosen.rows == ["zero-shot", "tuned"] and chosen.cols == ["MPJPE", "wrists"]
    assert [[v.value for v in row] for row in chosen.values] == [[9.41, 19.62], [8.39, 18.31]]
    assert chosen.values[1][1].error == 0.37
    assert plot.select(tables[0]).cols == ["runs", "MPJPE", "wrists"]  # every column holding a number

    # the blank label of a continuation row repeats the one above; regroup pairs rows across groups
    text = plot.select(tables[1], ["R18 fp32=fp32", "R18 int8=int8"], label=["Backbone", "precision"])
    assert [r[0].value for r in text.values] == [245.2, 135.6]
    assert plot.regroup(text, "Backbone") == (["R18"], ["ONNX CPU (ours / paper) fp32", "ONNX CPU (ours / paper) int8"],
                                               [[text.values[0][0], text.values[1][0]]])


def test_writes_pngs(page, tmp_path, plot):
    bars = tmp_path / "bars.png"
    chosen = plot.main([str(page), "--table", "1", "--out", str(bars), "--transpose", "--y", "MPJPE", "wrists",
                        "--title", "t", "--ylabel", "cm"])
    assert bars.read_bytes()[:8] == PNG and chosen.rows == ["zero-shot (no training)", "fine-tuned", "mean pose"]
    curve = tmp_path / "curve.png"
    chosen = plot.main([str(page), "--table", "3", "--out", str(curve), "--kind", "curve", "--transpose",
                        "--ref", "mean pose", "--log"])
    assert curve.read_bytes()[:8] == PNG
    assert chosen.headers == ["step 50", "100", "150"] and chosen.values[0][2] is None  # "stopped": a gap
    assert chosen.values[1][2].value == 20.34
    grouped = tmp_path / "grouped.png"
    plot.main([str(page), "--table", "2", "--out", str(grouped), "--label", "Backbone", "precision", "--group",
               "Backbone", "--rows", "R18 fp32=fp32", "R18 int8=int8", "--log"])
    assert grouped.read_bytes()[:8] == PNG


@pytest.mark.parametrize("args, message", [
    (["--table", "4"], "has no table 4: it holds tables 1 to 3"),
    (["--table", "1", "--y", "model"], "column 'model' of the table at line 3 has no number"),
    (["--table", "1", "--y", "PCK"], "column 'PCK' is not in the table"),
    (["--table", "1", "--rows", "x"], "row 'x' is not in the table"),
    (["--table", "1", "--kind", "curve"], "--kind curve needs --x COL"),
    (["--table", "1", "--kind", "curve", "--x", "runs"], "column 'runs' needs a number in every chosen row"),
])
def test_bad_input_is_a_clear_error(page, tmp_path, capsys, args, message, plot):
    with pytest.raises(SystemExit) as exit_:
        plot.main([str(page), "--out", str(tmp_path / "x.png"), *args])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_a_page_without_tables(tmp_path, plot):
    empty = tmp_path / "empty.md"
    empty.write_text("# Nothing\n\nprose only\n", encoding="utf-8")
    with pytest.raises(plot.TableError, match="holds no table"):
        plot.get_table(empty, 1)
