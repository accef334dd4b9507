"""Plot one table of a docs/results page from the page's own numbers, so that the page's command redraws its figure.

Run: ``.venv/bin/python benchmarks/plot_results.py docs/results/PAGE.md --list`` lists the page's tables (number,
columns, rows); ``... PAGE.md --table N --out docs/results/X.png [--kind bars|curve] ...`` plots table N.

Tables are markdown pipe tables and the aligned text tables the benchmarks print (inside a ``` block without a
language: columns at a ``----  ----`` ruler under the header, or else two or more spaces apart), numbered from 1 in
page order. A cell's value is its leading number: "309.1 ms / 9.8 ms" is 309.1, "8.39 ± 0.04" is 8.39 with a 0.04
error bar, markdown emphasis is ignored; a cell without one ("-", "--", "stopped") is a gap. A blank cell of a label
column repeats the label above it (a continuation row). Rows and columns are chosen as ``SEL[=SHOWN]``: SEL is a
label, a 1-based number or the start of exactly one label; SHOWN is the name on the plot (default SEL).

Kinds: ``bars``, a group per row and a bar per --y column (--transpose: a group per column, a bar per row;
--group COL: a group per value of that label column, a bar per column and row name, see ``regroup``);
``curve``, x from the --x column and a line per --y column (--transpose: a line per row, x the number in each --y
column's header, "step 50" is 50; --ref COL draws that column as each row's dashed reference line).
"""

from __future__ import annotations

import argparse
import re
import textwrap
from dataclasses import dataclass
from pathlib import Path

_FENCE = re.compile(r"^\s*(```+|~~~+)\s*(\S*)")
_PIPE_RULE = re.compile(r"^\s*\|?\s*:?-+:?\s*(\|\s*:?-+:?\s*)*\|?\s*$")
_TEXT_RULE = re.compile(r"^\s*-{2,}(\s+-{2,})+\s*$")
_NUMBER = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)(?:\s*±\s*(\d+\.?\d*))?")


class TableError(ValueError):
    """A page, table, row or column that cannot be plotted as asked."""


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    line: int  # the header's line on the page, from 1


@dataclass(frozen=True)
class Value:
    text: str  # the number as the page writes it
    value: float
    error: float | None = None


def clean(cell: str) -> str:
    return re.sub(r"[*`]", "", cell).replace("\\|", "|").strip()


def cell_value(cell: str) -> Value | None:
    """The leading number of a cell (with its ``± s``), or None for a cell without one."""
    m = _NUMBER.match(clean(cell))
    if not m:
        return None
    return Value(m.group(1), float(m.group(1)), float(m.group(2)) if m.group(2) else None)


def _pipe_cells(line: str) -> list[str]:
    return [clean(c) for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]


def _split(line: str) -> list[str]:
    return [c for c in re.split(r"\s{2,}", line.strip()) if c]


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _text_tables(block: list[tuple[int, str]]) -> list[Table]:
    out, j = [], 0
    while j < len(block):
        lineno, line = block[j]
        if j + 1 < len(block) and line.strip() and _TEXT_RULE.match(block[j + 1][1]):
            starts = [m.start() for m in re.finditer(r"-+", block[j + 1][1])]
            bounds = list(zip(starts, starts[1:] + [None]))
            rows, k = [], j + 2
            while k < len(block) and block[k][1].strip():
                rows.append([block[k][1][a:b].strip() for a, b in bounds])
                k += 1
            out.append(Table([line[a:b].strip() for a, b in bounds], rows, lineno))
            j = k
            continue
        header, rows, k = _split(line), [], j + 1
        while len(header) >= 2 and k < len(block) and not _TEXT_RULE.match(block[k][1]):
            cells = _split(block[k][1])
            if len(cells) == len(header) - 1 and _indent(block[k][1]) > _indent(line):
                cells = [""] + cells  # a continuation row: its label cell is blank
            if len(cells) not in (len(header), len(header) + 1) or (rows and len(cells) != len(rows[0])):
                break
            rows.append(cells)
            k += 1
        if rows:
            out.append(Table(header if len(rows[0]) == len(header) else [""] + header, rows, lineno))
            j = k
        else:
            j += 1
    return out


def read_tables(page: str | Path) -> list[Table]:
    """The page's tables in page order: pipe tables outside code blocks, text tables inside unlabelled ones."""
    lines = Path(page).read_text(encoding="utf-8").splitlines()
    tables, i = [], 0
    while i < len(lines):
        fence = _FENCE.match(lines[i])
        if fence:
            end = next((k for k in range(i + 1, len(lines)) if lines[k].strip().startswith(fence.group(1))), len(lines))
            if not fence.group(2) or fence.group(2) == "text":
                tables += _text_tables([(k + 1, lines[k]) for k in range(i + 1, end)])
            i = end + 1
        elif lines[i].lstrip().startswith("|") and i + 1 < len(lines) and _PIPE_RULE.match(lines[i + 1]):
            rows, k = [], i + 2
            while k < len(lines) and lines[k].lstrip().startswith("|"):
                rows.append(_pipe_cells(lines[k]))
                k += 1
            tables.append(Table(_pipe_cells(lines[i]), rows, i + 1))
            i = k
        else:
            i += 1
    return tables


def get_table(page: str | Path, number: int) -> Table:
    tables = read_tables(page)
    if not tables:
        raise TableError(f"{page} holds no table")
    if not 1 <= number <= len(tables):
        raise TableError(f"{page} has no table {number}: it holds tables 1 to {len(tables)} (--list shows them)")
    return tables[number - 1]


def pick(names: list[str], sel: str, what: str) -> tuple[int, str]:
    """``(index, shown name)`` of ``SEL[=SHOWN]`` among ``names``: an exact label, a 1-based number, a unique start."""
    sel, _, shown = sel.partition("=")
    shown = shown or sel
    exact = [i for i, n in enumerate(names) if n == sel]
    if len(exact) == 1:
        return exact[0], shown
    if not exact and sel.isdigit() and 1 <= int(sel) <= len(names):
        return int(sel) - 1, shown
    starts = [i for i, n in enumerate(names) if n.startswith(sel)] if not exact else exact
    if len(starts) == 1:
        return starts[0], shown
    listing = "; ".join(f"{i + 1}: {n!r}" for i, n in enumerate(names))
    raise TableError(f"{what} {sel!r} {'is ambiguous' if starts else 'is not in the table'} (its {what}s: {listing})")


@dataclass
class Selection:
    rows: list[str]  # shown row names
    cols: list[str]  # shown column names
    values: list[list[Value | None]]  # [row][col]
    headers: list[str]  # the chosen columns' headers as the page writes them
    cells: list[list[str]]  # the chosen rows' cells, label cells filled down
    header: list[str]  # the table's header, cleaned


def select(table: Table, rows: list[str] | None = None, cols: list[str] | None = None,
           label: list[str] | None = None, skip: list[str] = ()) -> Selection:
    """The chosen rows (named by the label columns) and numeric columns; every chosen column needs a number."""
    header = [clean(h) for h in table.header]
    label_idx = [pick(header, s, "column")[0] for s in (label or ["1"])]
    filled, last = [], [""] * len(header)
    for row in table.rows:
        row = [clean(c) for c in row] + [""] * (len(header) - len(row))
        last = [row[i] if (i not in label_idx or row[i]) else last[i] for i in range(len(header))]
        filled.append(last)
    names = [" ".join(r[i] for i in label_idx if r[i]) for r in filled]
    chosen_rows = [pick(names, s, "row") for s in rows] if rows else [(i, n) for i, n in enumerate(names)]
    skip_idx = set(label_idx) | {pick(header, s, "column")[0] for s in skip}
    if cols:
        chosen_cols = [pick(header, s, "column") for s in cols]
    else:
        chosen_cols = [(i, h) for i, h in enumerate(header) if i not in skip_idx
                       and any(cell_value(filled[r][i]) for r, _ in chosen_rows)]
    values = [[cell_value(filled[r][c]) for c, _ in chosen_cols] for r, _ in chosen_rows]
    for j, (c, shown) in enumerate(chosen_cols):
        if not any(v[j] for v in values):
            cells = ", ".join(repr(filled[r][c]) for r, _ in chosen_rows)
            raise TableError(f"column {shown!r} of the table at line {table.line} has no number in the chosen rows "
                             f"(its cells: {cells})")
    if not chosen_cols:
        raise TableError(f"the table at line {table.line} has no numeric column")
    return Selection([n for _, n in chosen_rows], [n for _, n in chosen_cols], values,
                     [header[c] for c, _ in chosen_cols], [filled[r] for r, _ in chosen_rows], header)


def regroup(chosen: Selection, column: str) -> tuple[list[str], list[str], list[list[Value | None]]]:
    """Bars grouped by a label column: ``(groups, series, values[group][series])``, a series per (column, row name).

    The rows of one group are told apart by their shown names, so rows with the same shown name in two groups
    (``--rows "ResNet18 fp32=fp32" "MobileNetV4S fp32=fp32"``) share a series; a series without a number is dropped.
    """
    at = pick(chosen.header, column, "column")[0]
    groups = list(dict.fromkeys(cells[at] for cells in chosen.cells))
    keys = list(dict.fromkeys((c, r) for c in range(len(chosen.cols)) for r in chosen.rows))
    table = {(cells[at], name, c): chosen.values[i][c] for i, (cells, name) in enumerate(zip(chosen.cells, chosen.rows))
             for c in range(len(chosen.cols))}
    keys = [k for k in keys if any(table.get((g, k[1], k[0])) for g in groups)]
    values = [[table.get((g, r, c)) for c, r in keys] for g in groups]
    return groups, [f"{chosen.cols[c]} {r}" for c, r in keys], values


def _wrap(name: str, width: int = 18) -> str:
    return "\n".join(textwrap.wrap(name, width)) or name


def plot_bars(ax, groups: list[str], series: list[str], values: list[list[Value | None]]) -> None:
    """values[group][series]; a gap draws no bar; each bar carries the page's number."""
    width = 0.8 / len(series)
    for s, name in enumerate(series):
        xs = [g + (s - (len(series) - 1) / 2) * width for g in range(len(groups)) if values[g][s]]
        vs = [values[g][s] for g in range(len(groups)) if values[g][s]]
        errors = [v.error or 0.0 for v in vs] if any(v.error for v in vs) else None
        bars = ax.bar(xs, [v.value for v in vs], width, yerr=errors, capsize=3, label=name)
        ax.bar_label(bars, [v.text for v in vs], fontsize=7, padding=2)
    ax.set_xticks(range(len(groups)), [_wrap(g) for g in groups])
    ax.grid(axis="y", alpha=0.3)


def plot_curves(ax, xs: list[float], series: list[str], values: list[list[Value | None]],
                refs: list[Value | None] | None = None, ref_name: str = "") -> None:
    """values[series][point] at xs; gaps are skipped; the last point of each line carries the page's number."""
    for s, name in enumerate(series):
        pts = [(x, v) for x, v in zip(xs, values[s]) if v]
        errors = [v.error or 0.0 for _, v in pts] if any(v.error for _, v in pts) else None
        line = ax.errorbar([x for x, _ in pts], [v.value for _, v in pts], yerr=errors, marker="o", capsize=3,
                           label=name)
        ax.annotate(pts[-1][1].text, (pts[-1][0], pts[-1][1].value), textcoords="offset points", xytext=(4, 4),
                    fontsize=8)
        if refs and refs[s]:
            ax.axhline(refs[s].value, color=line[0].get_color(), linestyle="--", linewidth=1,
                       label=f"{name}: {ref_name} {refs[s].text}")
    ax.grid(alpha=0.3)


def _header_number(header: str) -> float:
    m = re.search(r"[+-]?\d+\.?\d*", header)
    if not m:
        raise TableError(f"column {header!r} has no number in its header to serve as x (--transpose curve)")
    return float(m.group())


def main(argv: list[str] | None = None) -> Selection | None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("page", help="a markdown page, e.g. docs/results/latency.md")
    parser.add_argument("--list", action="store_true", help="list the page's tables and stop")
    parser.add_argument("--table", type=int, help="which table, from 1 in page order (--list shows them)")
    parser.add_argument("--out", help="the PNG to write")
    parser.add_argument("--kind", choices=("bars", "curve"), default="bars")
    parser.add_argument("--transpose", action="store_true", help="bars: a group per column; curve: a line per row")
    parser.add_argument("--label", nargs="+", metavar="COL", help="the columns naming a row (default: the first)")
    parser.add_argument("--rows", nargs="+", metavar="SEL[=SHOWN]", help="the rows, in this order (default: all)")
    parser.add_argument("--y", nargs="+", metavar="SEL[=SHOWN]", help="the columns (default: every numeric one)")
    parser.add_argument("--group", metavar="COL", help="bars: a group per value of this label column (see regroup)")
    parser.add_argument("--x", metavar="COL", help="curve: the column giving x")
    parser.add_argument("--ref", metavar="COL[=SHOWN]", help="transposed curve: a reference column, dashed per row")
    parser.add_argument("--log", action="store_true", help="a logarithmic value axis")
    parser.add_argument("--title", default="")
    parser.add_argument("--xlabel", default="")
    parser.add_argument("--ylabel", default="")
    args = parser.parse_args(argv)
    try:
        if args.list:
            for n, t in enumerate(read_tables(args.page), 1):
                print(f"table {n} (line {t.line}): columns {[clean(h) for h in t.header]}")
                print(f"  rows {[clean(r[0]) for r in t.rows]}")
            return None
        if args.table is None or not args.out:
            parser.error("--table and --out are needed (or --list)")
        table = get_table(args.page, args.table)
        skip = [s for s in (args.x, args.ref) if s]
        chosen = select(table, args.rows, args.y, args.label, [s.partition("=")[0] for s in skip])
        columns = [list(col) for col in zip(*chosen.values)]
        if args.kind == "bars":
            if args.group:
                groups, series, values = regroup(chosen, args.group)
            else:
                groups, series, values = ((chosen.cols, chosen.rows, columns) if args.transpose
                                          else (chosen.rows, chosen.cols, chosen.values))
            width = max(6.4, 1.5 + len(groups) * (0.9 + 0.3 * len(series)))
        else:
            refs, ref_name, width = None, "", 7.0
            if args.transpose:
                xs, series, values = [_header_number(h) for h in chosen.headers], chosen.rows, chosen.values
                if args.ref:
                    ref = select(table, args.rows, [args.ref], args.label)
                    refs, ref_name = [r[0] for r in ref.values], ref.cols[0]
            elif not args.x:
                raise TableError("--kind curve needs --x COL (or --transpose)")
            else:
                x = [r[0] for r in select(table, args.rows, [args.x], args.label).values]
                if not all(x):
                    raise TableError(f"column {args.x!r} needs a number in every chosen row to serve as x")
                xs, series, values = [v.value for v in x], chosen.cols, columns
    except (TableError, OSError) as err:
        parser.error(str(err))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(width, 4.4))
    if args.kind == "bars":
        plot_bars(ax, groups, series, values)
    else:
        plot_curves(ax, xs, series, values, refs, ref_name)
    if args.log:
        from matplotlib.ticker import LogFormatter

        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(LogFormatter(labelOnlyBase=False))  # 100, not 10^2
        ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(1, 0.4)))
    top = ax.get_ylim()[1]
    ax.set_ylim(top=top * 1.6 if args.log else top * 1.06)  # room for the numbers above the bars
    ax.set_title(textwrap.fill(args.title, int(width * 10)))
    ax.set_xlabel(args.xlabel)
    ax.set_ylabel(args.ylabel)
    if args.kind == "bars":
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the axes: it hides no bar
    else:
        ax.legend(fontsize=8)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110, bbox_inches="tight")  # the legend beside the axes widens it
    plt.close(fig)
    print(f"wrote {args.out}")
    return chosen


if __name__ == "__main__":
    main()
