"""Every command in README.md and docs/USAGE.md runs: README's Python example as
written, the CLI commands through ``--dry-run`` (full validation, no training: the
hopper jobs take GPU-hours), ``--resume`` and ``plot`` on a real tiny run.
``make train`` runs in tests/test_cli.py (test_quickstart_trains, with make test-all), ``make test``
is this suite."""

import json
import os
import re
import shlex
import subprocess
import sys

import pytest

from d2ac_jax import plot as plot_cli
from d2ac_jax import train as train_cli

PY = ".venv/bin/python"  # what README's and USAGE's commands run: a bare python may be another interpreter
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
README = open(os.path.join(ROOT, "README.md")).read()
USAGE = open(os.path.join(ROOT, "docs", "USAGE.md")).read()  # the reference the README points to
TINY = ["--env", "point", "--set", "hidden=[16,16]", "--set", "episode_length=10", "--num-envs", "2",
        "--total-steps", "400", "--set", "warmup_steps=40", "--set", "log_every=80", "--eval-every", "200",
        "--set", "eval_episodes=2", "--set", "batch_size=8", "--set", "buffer_size=400", "--no-tensorboard"]


def blocks(lang, text=README):
    return re.findall(rf"```{lang}\n(.*?)```", text, re.S)


def commands(prefix):
    """The command lines starting with ``prefix`` in the bash blocks of README.md and docs/USAGE.md."""
    out = []
    for block in blocks("bash") + blocks("bash", USAGE):
        for line in block.splitlines():
            line = line.split("#")[0].strip()
            if line.startswith(prefix):
                out.append(shlex.split(line)[len(shlex.split(prefix)):])
    return out


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    dirs = []
    for seed in (0, 1):
        out = str(tmp_path_factory.mktemp("run") / "r")
        assert train_cli.main(TINY + ["--seed", str(seed), "--out", out]) == 0
        dirs.append(out)
    return dirs


def test_readme_lists_the_two_commands():
    assert "make train" in README and "make test" in README


def test_commands_name_the_venv_python():
    """No command starts with a bare ``python``: outside the venv that is another interpreter, without JAX."""
    for block in blocks("bash") + blocks("bash", USAGE):
        for line in block.splitlines():
            assert not re.match(r"\s*python3? ", line), line
    assert "source .venv/bin/activate" in README


def test_tensorboard_suggestion_says_how_to_install_it():
    assert "--logdir RUN_DIR/tb" in USAGE and ".venv/bin/pip install tensorboard" in USAGE


def test_python_example_runs_as_written():
    (code,) = blocks("python")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "JAX_PLATFORMS": "cpu"}, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().endswith("(10,)")


def test_train_commands_validate(tiny_runs, capsys):
    cmds = commands(PY + " -m d2ac_jax.train")
    assert len(cmds) >= 3
    for args in cmds:
        args = [tiny_runs[0] if a == "runs/RUN_DIR" else a for a in args]
        rc = train_cli.main(args + ["--dry-run"])
        out = capsys.readouterr()
        assert rc == 0, (args, out.err)
        assert "# SDR window" in out.out


def test_resume_command_continues_a_run(tiny_runs):
    (args,) = [a for a in commands(PY + " -m d2ac_jax.train") if "--resume" in a]
    args = [tiny_runs[0] if a == "runs/RUN_DIR" else a for a in args]
    summary = os.path.join(tiny_runs[0], "summary.json")
    with open(summary) as f:
        before = json.load(f)["env_steps"]
    assert before < 600
    assert train_cli.main(args + ["--total-steps", "600"]) == 0
    with open(summary) as f:
        after = json.load(f)
    assert after["finished"] and after["env_steps"] >= 600  # trained on, to the new total


def test_plot_command(tiny_runs, tmp_path):
    (args,) = commands(PY + " -m d2ac_jax.plot")
    out = str(tmp_path / "curves.png")
    args = [{"runs/RUN_A": tiny_runs[0], "runs/RUN_B": tiny_runs[1], "curves.png": out}.get(a, a) for a in args]
    assert plot_cli.main(args) == 0
    with open(out, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_paper_table_command_parses(tmp_path):
    """The paper_table command of docs/USAGE.md, writing its (empty) table only: the runs take GPU-hours."""
    sys.path.insert(0, os.path.join(ROOT, "experiments"))
    import paper_table

    first, *others = commands(PY + " experiments/paper_table.py")
    out = str(tmp_path / "paper")
    here = lambda a: [out if x == "results/paper" else x for x in a]  # noqa: E731
    args = here(first)
    assert paper_table.main(args + ["--table-only"]) == 3  # 3: runs left (none has run here)
    text = open(os.path.join(out, "RESULTS.md")).read()
    assert "Not all runs have finished" in text and "| hopper_d2ac | not run |" in text
    assert "| Uniform | State Aug-MLP |" in text and "2827.3 ± 235.9" in text  # paper's hopper D2AC, uniform
    # The others parse too: training ones as dry runs (they print what they would run), tables as they are.
    assert others
    for other in others:
        table = "--table-only" in other
        rest = [a for a in here(other) if a != "--dry-run" and not (table and a == "--table-only")]
        want = 3 if table else 0
        assert paper_table.main(rest + (["--table-only"] if table else ["--dry-run"])) == want, other
