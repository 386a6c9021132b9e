"""The training progress bar fits the terminal: in 80 columns it keeps a bar and the eval return.

rich's own layout shrank every column in proportion, down to a one-cell bar in 80 columns
(d2ac_jax/progress.py). Rendered here as a terminal of ``COLUMNS`` columns would show it.
"""

import io
import re

import pytest
from rich.console import Console

from d2ac_jax.progress import MAX_BAR, MIN_BAR, TrainingProgress, fit_widths

ANSI = re.compile(r"\x1b\[[0-9;?]*[a-zA-Z]")
BAR_CELLS = re.compile(r"[━╸╺]+")


def shown_line(monkeypatch, columns: int, **fields) -> str:
    """The progress line a terminal of ``columns`` columns (the COLUMNS variable) shows last."""
    monkeypatch.setenv("COLUMNS", str(columns))
    out = io.StringIO()
    console = Console(file=out, force_terminal=True, color_system=None, soft_wrap=True)
    assert console.width == columns  # rich takes COLUMNS for a terminal it cannot ask
    with TrainingProgress(console) as bar:
        task = bar.add_task("training", total=20_000_000, completed=0, rates="", eval="-")
        bar.update(task, completed=10_240_000, rates="1,234,567 env/s 61,728 upd/s",
                   eval=fields.get("eval", "3182.0 ± 116.8"))
    return ANSI.sub("", out.getvalue().split("\r")[-1]).rstrip()


@pytest.mark.parametrize("columns", [80, 100])
def test_bar_shows_in_narrow_terminals(monkeypatch, columns):
    line = shown_line(monkeypatch, columns)
    assert len(line) <= columns, line
    assert "10,240,000/20,000,000" in line and "eval 3182.0 ± 116.8" in line, line
    start = BAR_CELLS.search(line).start()  # half done: the filled half starts the bar
    assert line.index("10,240,000") - 1 - start >= MIN_BAR, line  # the bar's cells, filled and not


def test_wide_terminal_shows_everything(monkeypatch):
    line = shown_line(monkeypatch, 200)
    for text in ("training", "env steps", "1,234,567 env/s 61,728 upd/s", "eval 3182.0 ± 116.8"):
        assert text in line, line


def test_long_eval_text_is_cut_not_the_bar(monkeypatch):
    sweep = "; ".join(f"{d} -1234.5 ± 67.8" for d in ("gamma", "uniform", "double_gaussian", "constant:5"))
    line = shown_line(monkeypatch, 80, eval=sweep)
    assert len(line) <= 80 and "…" in line and "eval gamma -1234.5" in line, line


def test_fit_widths_drops_in_order():
    widths = {"description": 8, "counts": 21, "steps_word": 9, "rates": 28, "eval": 17, "elapsed": 7,
              "remaining": 7}
    shown, bar, cut = fit_widths(widths, 200)
    assert shown == list(widths) and bar == MAX_BAR and cut is None
    shown, bar, cut = fit_widths(widths, 80)
    assert "rates" not in shown and bar >= MIN_BAR and cut is None
    assert sum(widths[n] for n in shown) + len(shown) + bar <= 80
