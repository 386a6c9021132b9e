"""The training progress bar: rich's ``Progress`` with columns that fit the terminal.

rich lays its columns out as a table and, when they are wider than the terminal, shrinks
every column in proportion: in 80 columns the bar itself went down to one cell and the
times to an ellipsis. :class:`TrainingProgress` instead measures its columns at every
refresh (so a resized terminal is followed) and leaves out the least useful ones, in
``DROP_ORDER``, until the line fits with a bar of at least ``MIN_BAR`` cells; the eval text,
the last one standing, is cut with an ellipsis. Widths are in terminal cells.
"""

from __future__ import annotations

from rich.progress import BarColumn, Progress, ProgressColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.text import Text

__all__ = ["TrainingProgress", "fit_widths", "MIN_BAR", "MAX_BAR"]

MIN_BAR, MAX_BAR = 10, 40  # bar cells: fewer reads as noise; rich's default width is the most
# Columns left out first when the line is too wide: rates (also in train.jsonl), elapsed time,
# the "training" label, then the word "env steps" after the counts.
DROP_ORDER = ("rates", "elapsed", "description", "steps_word")


class _EvalColumn(ProgressColumn):
    """``eval <text>``, cut to ``max_width`` cells (None: whole)."""

    def __init__(self):
        super().__init__()
        self.max_width: int | None = None

    def render(self, task) -> Text:
        text = Text(f"eval {task.fields['eval']}", no_wrap=True, overflow="ellipsis")
        if self.max_width is not None:
            text.truncate(self.max_width, overflow="ellipsis")
        return text


def fit_widths(widths: dict[str, int], width: int) -> tuple[list[str], int, int | None]:
    """Which columns to show in ``width`` cells: ``(names, bar cells, eval cells or None)``.

    ``widths``: each column's cells (names of ``DROP_ORDER``, ``"counts"``, ``"eval"`` and
    ``"remaining"``; the bar is not among them). Columns are one cell apart. Pure.
    """
    shown = list(widths)

    def room() -> int:  # cells left for the bar
        return width - sum(widths[n] for n in shown) - len(shown)  # a space between each and the bar

    for name in DROP_ORDER:
        if room() >= MIN_BAR:
            break
        if name in shown:
            shown.remove(name)
    eval_cells = None
    if room() < MIN_BAR and "eval" in shown:
        eval_cells = max(len("eval …"), widths["eval"] - (MIN_BAR - room()))
        widths = {**widths, "eval": eval_cells}
    return shown, max(1, min(MAX_BAR, room())), eval_cells


class TrainingProgress(Progress):
    """One task's bar: label, bar, env step counts, rates, eval return, elapsed and remaining time.

    The task's fields: ``rates`` and ``eval`` (text). Columns that do not fit the console's
    width are left out (:func:`fit_widths`).
    """

    def __init__(self, console, disable: bool = False):
        self._named = {
            "description": TextColumn("[progress.description]{task.description}"),
            "counts": TextColumn("{task.completed:,.0f}/{task.total:,.0f}"),
            "steps_word": TextColumn("env steps"),
            "rates": TextColumn("{task.fields[rates]}"),
            "eval": _EvalColumn(),
            "elapsed": TimeElapsedColumn(),
            "remaining": TimeRemainingColumn(),
        }
        self._bar = BarColumn(bar_width=MAX_BAR)
        self._width_of = console  # (rich's own console attribute exists only once __init__ has set it up)
        super().__init__(*self._ordered(list(self._named)), console=console, disable=disable)

    def _ordered(self, names: list[str]) -> list:
        order = ["description", "bar", "counts", "steps_word", "rates", "eval", "elapsed", "remaining"]
        return [self._bar if n == "bar" else self._named[n] for n in order if n == "bar" or n in names]

    def make_tasks_table(self, tasks):
        tasks = [t for t in tasks if t.visible]
        eval_column = self._named["eval"]
        eval_column.max_width = None
        widths = {name: max((self._width_of.measure(column(t)).maximum for t in tasks), default=0)
                  for name, column in self._named.items()}
        shown, self._bar.bar_width, eval_column.max_width = fit_widths(widths, self._width_of.width)
        self.columns = tuple(self._ordered(shown))
        return super().make_tasks_table(tasks)
