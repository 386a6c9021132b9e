"""The committed results agree with the code and the docs: ``paper_table.py --table-only`` on a
copy of results/paper rewrites results/paper/RESULTS.md as committed, every table that
docs/RESULTS.md copies from it (final returns, the check, D2AC against the others) holds the
same rows, and docs/RESULTS.md shows the learning curves as the per-env figures the script
draws (``curves_<env>.png``, one panel per delay), one for every env that has curves; and every
Markdown table in the docs has its rule line and full rows."""

import os
import re
import shutil
import sys

import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "results", "paper")
sys.path.insert(0, os.path.join(ROOT, "experiments"))
import paper_table  # noqa: E402
from d2ac_jax import config as config_lib  # noqa: E402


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
def generated_dir(tmp_path_factory):
    """The directory paper_table writes now (RESULTS.md and the figures), from a copy of the run
    directories (without their TensorBoard logs, which the table does not read)."""
    out = tmp_path_factory.mktemp("paper")
    for name in os.listdir(RESULTS):
        if os.path.isdir(os.path.join(RESULTS, name)):
            shutil.copytree(os.path.join(RESULTS, name), out / name, ignore=shutil.ignore_patterns("tb"))
    code = paper_table.main(["--out", str(out), "--table-only"])
    assert code in (0, 3)  # 3: some programs have not run yet
    return out


@pytest.fixture(scope="module")
def generated(generated_dir):
    """results/paper/RESULTS.md as paper_table writes it now."""
    with open(generated_dir / "RESULTS.md") as f:
        return f.read()


@pytest.fixture(scope="module")
def docs():
    with open(os.path.join(ROOT, "docs", "RESULTS.md")) as f:
        return f.read()


@pytest.fixture(scope="module")
def sdr_docs():
    with open(os.path.join(ROOT, "docs", "SDR_LAW.md")) as f:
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


def test_docs_show_every_env_learning_curve_figure(generated, generated_dir, docs):
    """One figure per env that has learning curves: the script draws it, it is committed, and
    docs/RESULTS.md embeds it (the curves as numbers stay in results/paper/RESULTS.md)."""
    envs = {title.split(",")[0] for title in _curve_tables(generated)}
    assert envs
    shown = set(re.findall(r"!\[[^\]]*\]\(\.\./results/paper/curves_([a-z0-9]+)\.png\)", docs))
    assert shown == envs
    for env in envs:
        assert os.path.getsize(generated_dir / f"curves_{env}.png") > 0
        with open(os.path.join(RESULTS, f"curves_{env}.png"), "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"


SDR_LAW = os.path.join(ROOT, "results", "sdr_law")
# The paper table's D2AC runs (walker2d's program ran in two parts, two delays each).
SDR_LAW_REFERENCES = ("hopper:send/fallback (256 x 13)=results/paper/hopper_d2ac",
                      "walker2d:send/fallback (256 x 13)=results/paper/walker2d_d2ac_part1",
                      "walker2d:send/fallback (256 x 13)=results/paper/walker2d_d2ac_part2")


def test_sdr_law_tables_in_the_docs_are_what_the_study_runs_give(tmp_path, sdr_docs):
    """``sdr_law_study.py --table-only`` on a copy of results/sdr_law writes the committed
    RESULTS.md, and docs/SDR_LAW.md holds its final-return rows: hopper's table, then walker2d's."""
    import sdr_law_study

    out = tmp_path / "sdr_law"
    shutil.copytree(SDR_LAW, out)
    references = []
    for item in SDR_LAW_REFERENCES:
        label, _, directory = item.partition("=")
        references += ["--reference", f"{label}={os.path.join(ROOT, directory)}"]
    sdr_law_study.main(["--out", str(out), "--envs", "hopper,walker2d", "--table-only", *references])
    generated = (out / "RESULTS.md").read_text().splitlines()
    with open(os.path.join(SDR_LAW, "RESULTS.md")) as f:
        committed = f.read().splitlines()
    assert [l for l in generated if not l.startswith("Reference")] == \
        [l for l in committed if not l.startswith("Reference")]
    section = sdr_docs.split("## Target laws at 4096 x 204", 1)[1]
    hopper, walker2d = "\n".join(generated).split("### walker2d")
    header = "| variant (law/unapplied[/return][/layout][/tag]) |"  # the final returns (margins: linked)
    assert _table_after(section, header) == _table_after(hopper, header)
    rows = _table_after(walker2d, header)
    assert rows and _table_after(section.split("Walker2d:", 1)[1], header) == rows
    assert "../results/sdr_law/RESULTS.md" in section


TARGET_SCREEN = os.path.join(ROOT, "results", "target_screen")


def _regenerate_with_references(tmp_path, source: str, envs: str, variants: str, budget=(), extra=()):
    """``sdr_law_study.py --table-only`` on a copy of ``source`` with its references.txt; the copy."""
    import sdr_law_study

    out = tmp_path / os.path.basename(source)
    shutil.copytree(source, out)
    with open(os.path.join(source, "references.txt")) as f:
        pairs = [line.strip().split("=", 1) for line in f if line.strip()]
    # Absolute directories, so the copy reads the same runs.
    references = [a for label, d in pairs for a in ("--reference", f"{label}={os.path.join(ROOT, d)}")]
    sdr_law_study.main(["--out", str(out), "--envs", envs, "--variants", variants, "--table-only", *references,
                        *budget, *extra])
    return out


def _same_but_references(generated: list[str], committed_path: str) -> None:
    with open(committed_path) as f:
        committed = f.read().splitlines()
    assert [l for l in generated if not l.startswith("Reference")] == \
        [l for l in committed if not l.startswith("Reference")]


@pytest.mark.parametrize("updates", [None, 122400, 204000])
def test_target_screen_tables_in_the_docs_are_what_the_runs_give(tmp_path, sdr_docs, updates):
    """``sdr_law_study.py --table-only`` with results/target_screen/references.txt writes the
    committed RESULTS.md (RESULTS_<N>.md at a budget of N updates), and docs/SDR_LAW.md holds the
    rows of the budgets it shows."""
    budget = [] if updates is None else ["--updates", str(updates)]
    out = _regenerate_with_references(tmp_path, TARGET_SCREEN, "hopper,walker2d", "send/fallback", budget)
    name = "RESULTS.md" if updates is None else f"RESULTS_{updates}.md"
    generated = (out / name).read_text().splitlines()
    _same_but_references(generated, os.path.join(TARGET_SCREEN, name))
    section = sdr_docs.split("## Crediting each action its own reward", 1)[1].split("\n## ", 1)[0]
    hopper = "\n".join(generated).split("### walker2d")[0]
    rows = _table_after(hopper, "| variant (law/unapplied[/return][/layout][/tag]) |")
    assert len(rows) == 6
    if updates == 204000:  # the budget the docs show (122,400's is linked)
        assert all(row in section for row in rows)


def test_default_screen_table_in_the_docs_is_what_the_runs_give(tmp_path, sdr_docs):
    """The default's hopper screen (results/default_screen, 2.08e5 updates) regenerates as committed,
    docs/SDR_LAW.md's section shows its final-return rows, and its first row, the default, is above
    the paper's D2AC in every cell (what the section says)."""
    source = os.path.join(ROOT, "results", "default_screen")
    out = _regenerate_with_references(tmp_path, source, "hopper", "hindsight/fallback", ["--updates", "208000"],
                                      ["--baseline", "hindsight/fallback obs 4096x204"])
    generated = (out / "RESULTS_208000.md").read_text().splitlines()
    _same_but_references(generated, os.path.join(source, "RESULTS_208000.md"))
    rows = _table_after("\n".join(generated), "| variant (law/unapplied[/return][/layout][/tag]) |")
    section = sdr_docs.split("## The default: in-flight input at 256 x 13", 1)[1].split("\n## ", 1)[0]
    assert len(rows) == 8 and all(row in section for row in rows)
    default = rows[0].split(" | ")
    assert default[0] == "| hindsight/fallback in_flight 256x13"
    finals = [float(c.strip("* |").split(" ± ")[0]) for c in default[1:]]
    paper = [paper_table.PAPER[("hopper", d)]["d2ac"][0] for d in ("gamma", "uniform", "double_gaussian", "constant:5")]
    assert all(f > p for f, p in zip(finals, paper)), (finals, paper)
    # The runs are the default's learner keys (but the budget and layout flags they were given).
    with open(os.path.join(source, "runs", "hopper_hindsight_in_flight_256x13_c5_uniform", "config.yaml")) as f:
        run = yaml.safe_load(f)
    defaults = config_lib.load_yaml(os.path.join(ROOT, "configs", "hopper.yaml"))
    for key in ("sdr_law", "sdr_unapplied", "sdr_return", "sdr_input", "critic_obs", "num_envs", "updates_per_step"):
        assert run[key] == getattr(defaults, key), key


def test_pendulum_in_flight_table_in_the_docs_is_what_the_runs_give(tmp_path, sdr_docs):
    """The four-delay pendulum table (single-delay and two-delay runs as references) regenerates
    as committed, and docs/SDR_LAW.md shows its final-return rows."""
    source = os.path.join(ROOT, "results", "pendulum_in_flight")
    out = _regenerate_with_references(tmp_path, source, "pendulum", "hindsight/fallback")
    generated = (out / "RESULTS.md").read_text().splitlines()
    _same_but_references(generated, os.path.join(source, "RESULTS.md"))
    rows = _table_after("\n".join(generated), "| variant (law/unapplied[/return][/layout][/tag]) |")
    assert len(rows) == 4 and all(row in sdr_docs for row in rows)


def test_cpu_sweep_table_in_usage_is_what_the_runs_give(tmp_path):
    """``cpu_sweep.py --table-only`` on a copy of results/cpu_sweep writes the committed
    RESULTS.md, and docs/USAGE.md holds its rows."""
    import cpu_sweep

    out = tmp_path / "cpu_sweep"
    shutil.copytree(os.path.join(ROOT, "results", "cpu_sweep"), out)
    cpu_sweep.main(["--out", str(out), "--table-only"])
    generated = (out / "RESULTS.md").read_text()
    with open(os.path.join(ROOT, "results", "cpu_sweep", "RESULTS.md")) as f:
        committed = f.read()
    rows = _table_after(generated, "| policy |")
    assert rows == _table_after(committed, "| policy |") and len(rows) == 4
    with open(os.path.join(ROOT, "docs", "USAGE.md")) as f:
        assert _table_after(f.read(), "| policy |") == rows


def test_long_run_tables_in_the_docs_are_what_the_runs_give(tmp_path, sdr_docs):
    """``front_door_study.py`` on a copy of each committed long-run directory writes its
    committed RESULTS.md, and docs/SDR_LAW.md holds the rows of each directory it shows."""
    import front_door_study

    # (name, flags, whether the docs copy its table: the pendulum ones are summarised by
    # results/pendulum_in_flight's, tested below)
    for name, flags, shown in (
            ("pendulum_uniform", ["--target", "none", "--title", "pendulum, uniform delay (CPU)"], False),
            ("pendulum_constant5", ["--target", "none", "--title", "pendulum, constant 5 delay (CPU)"], False),
            ("front_door", [], True),
            ("hopper_dg8", ["--target", "none", "--title", "hopper, double Gaussian delay, 8 seeds"], True),
            ("late_fall", ["--target", "none", "--title", "hopper, no delay"], True)):
        out = tmp_path / name
        shutil.copytree(os.path.join(ROOT, "results", name), out)
        front_door_study.main(["--out", str(out), *flags])
        generated = (out / "RESULTS.md").read_text()
        with open(os.path.join(ROOT, "results", name, "RESULTS.md")) as f:
            assert f.read() == generated
        rows = _table_after(generated, "| run (law/unapplied layout) |")
        if shown:
            assert len(rows) >= 2 and all(row in sdr_docs for row in rows)


def _section(text: str, title: str) -> str:
    """The text of the ``## title`` section, up to the next ``## ``."""
    return text.split(f"\n## {title}\n", 1)[1].split("\n## ", 1)[0]


def test_env_throughput_table_in_benchmarks_is_the_json():
    """docs/BENCHMARKS.md's "Env throughput per task" table holds results/benchmarks/env_throughput.json:
    one row per env, a column of delayed env steps/s per batch size, then the compile seconds in
    the header's order, each cell as the JSON's number; its provenance line names the command and
    the code commit."""
    import json

    with open(os.path.join(ROOT, "results", "benchmarks", "env_throughput.json")) as f:
        source = json.load(f)["sources"]["A"]
    with open(os.path.join(ROOT, "docs", "BENCHMARKS.md")) as f:
        section = _section(f.read(), "Env throughput per task")
    lines = section.splitlines()
    header = next(k for k, line in enumerate(lines) if line.startswith("| env |"))
    cells = [c.strip() for c in lines[header].strip("|").split("|")]
    sizes = [int(c.removesuffix(" envs")) for c in cells[1:-1]]
    compile_sizes = [int(n) for n in re.fullmatch(r"compile s \(([\d / ]+)\)", cells[-1]).group(1).split(" / ")]
    table = {}
    for row in _rows_below(lines, header):
        env, *rates, compiles = [c.strip() for c in row.strip("|").split("|")]
        assert len(rates) == len(sizes)
        for n, rate in zip(sizes, rates):
            table.setdefault((env, n), {})["delayed_env_steps_per_s"] = int(rate.replace(",", ""))
        for n, seconds in zip(compile_sizes, compiles.split(" / "), strict=True):
            table.setdefault((env, n), {})["delayed_compile_s"] = float(seconds)
    rows = {(r["env"], r["num_envs"]): {k: r[k] for k in ("delayed_env_steps_per_s", "delayed_compile_s")}
            for r in source["rows"]}
    assert len(rows) == 12 and table == rows
    provenance = next(line for line in lines if line.startswith("- A: "))
    assert f"`{source['provenance']['command']}`" in provenance
    assert f"code `{source['provenance']['commit']}`" in provenance
    assert source["provenance"]["date"] in provenance


def _cells(line: str) -> int:
    """The cells of a table line, not counting '|' inside inline code."""
    return re.sub(r"`[^`]*`", "", line).strip().strip("|").count("|") + 1


@pytest.mark.parametrize("name", ["README.md", *(f"docs/{n}" for n in sorted(os.listdir(os.path.join(ROOT, "docs")))
                                                  if n.endswith(".md"))])
def test_every_table_in_the_docs_has_its_rule_line_and_full_rows(name):
    """A table whose |---| line is missing renders as text: each block of '|' lines must be a
    header, a rule with as many cells, then rows with as many."""
    with open(os.path.join(ROOT, name)) as f:
        lines = f.read().splitlines()
    starts = [k for k, line in enumerate(lines) if line.startswith("|") and (k == 0 or not lines[k - 1].startswith("|"))]
    assert starts, f"{name} has no table"
    for k in starts:
        width = _cells(lines[k])
        assert re.fullmatch(r"\|( *:?-+:? *\|)+", lines[k + 1]), f"{name}:{k + 2} is not a rule line"
        for j, line in enumerate(lines[k + 1:], k + 2):
            if not line.startswith("|"):
                break
            assert _cells(line) == width, f"{name}:{j} has {_cells(line)} cells, its header {width}"
