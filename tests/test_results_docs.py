"""The committed results agree with the code and the docs: ``paper_table.py --table-only`` on a
copy of results/paper rewrites results/paper/RESULTS.md as committed, and every table that
docs/RESULTS.md copies from it (final returns, the check, D2AC against the others, the
learning curves) holds the same rows."""

import os
import re
import shutil
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "results", "paper")
sys.path.insert(0, os.path.join(ROOT, "experiments"))
import paper_table  # noqa: E402


def _without_command(text: str) -> str:
    return "\n".join(line for line in text.splitlines() if not line.startswith("Command:"))


def _rows_below(lines: list[str], header: int) -> list[str]:
    """The data rows of the table whose header is ``lines[header]``."""
    rows = []
    for line in lines[header + 2:]:  # past the header and its |---| line
        if not line.startswith("|"):
            break
        rows.append(line)
    return rows


def _table_after(text: str, header_start: str) -> list[str]:
    """The data rows of the first table whose header line starts with ``header_start``."""
    lines = text.splitlines()
    return _rows_below(lines, next(k for k, line in enumerate(lines) if line.startswith(header_start)))


def _curve_tables(text: str) -> dict[str, list[str]]:
    """``{"hopper, d2ac": rows}`` for every 'Env, Method (note):' line followed by a curve table."""
    lines = text.splitlines()
    return {re.sub(r" \(.*\)", "", line[:-1]).lower(): _rows_below(lines, k + 2)
            for k, line in enumerate(lines[:-2]) if line.endswith(":") and lines[k + 2].startswith("| env steps |")}


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """results/paper/RESULTS.md as paper_table writes it now, from a copy of the run directories
    (without their TensorBoard logs, which the table does not read)."""
    out = tmp_path_factory.mktemp("paper")
    for name in os.listdir(RESULTS):
        if os.path.isdir(os.path.join(RESULTS, name)):
            shutil.copytree(os.path.join(RESULTS, name), out / name, ignore=shutil.ignore_patterns("tb"))
    code = paper_table.main(["--out", str(out), "--table-only"])
    assert code in (0, 3)  # 3: some programs have not run yet
    with open(out / "RESULTS.md") as f:
        return f.read()


@pytest.fixture(scope="module")
def docs():
    with open(os.path.join(ROOT, "docs", "RESULTS.md")) as f:
        return f.read()


def test_committed_table_is_what_the_runs_give(generated):
    with open(os.path.join(RESULTS, "RESULTS.md")) as f:
        committed = f.read()
    assert _without_command(committed) == _without_command(generated)


@pytest.mark.parametrize("header", ["| Delay | Method |", "| Env | Delay | D2AC beats SAC",
                                    "| Env | Delay | Method | D2AC - method |"])
def test_docs_copy_each_results_table(generated, docs, header):
    ours = _table_after(generated, header)
    assert len(ours) > 0
    assert _table_after(docs, header) == ours


def test_docs_copy_every_learning_curve(generated, docs):
    ours, copied = _curve_tables(generated), _curve_tables(docs)
    assert ours and set(copied) == set(ours)
    for title, rows in ours.items():
        assert copied[title] == rows, title
