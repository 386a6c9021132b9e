"""``--env FILE.py:FACTORY`` and ``--env package.module:FACTORY``: your own env, end to end.

The env is docs/EXTENDING.md's example, taken from its code block, so the docs' code is what
trains here: from the command line in its own process (a relative path, under a delay), then
resumed from another directory, and in a delay sweep. The same runs check the printed
evaluation lines and summary.json's numbers. Bad factories are refused in one line, exit 2.
"""

import os
import re
import shlex
import subprocess
import sys

import numpy as np
import pytest
import yaml

from d2ac_jax import config as config_lib
from d2ac_jax.envs import registry
from d2ac_jax.run_log import read_jsonl
from d2ac_jax.train import build_parser, main
from test_cli import assert_one_line_error, cache_dir, cli, sub_env, summary  # noqa: F401

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXTENDING = open(os.path.join(REPO, "docs", "EXTENDING.md")).read()
# Warm-up 40 env steps (20 iterations of 2 envs), then chunks of 40 iterations (80 env steps).
TINY = ["--set", "hidden=[16,16]", "--set", "episode_length=20", "--num-envs", "2", "--set", "warmup_steps=40",
        "--set", "log_every=80", "--eval-every", "160", "--set", "eval_episodes=3", "--set", "batch_size=8",
        "--set", "buffer_size=2000", "--checkpoint-every", "160", "--no-tensorboard"]


def doc_env_code() -> str:
    """The Python block of docs/EXTENDING.md that defines the example env (first line ``# rail.py``)."""
    (code,) = [b for b in re.findall(r"```python\n(.*?)```", EXTENDING, re.S) if b.startswith("# rail.py")]
    return code


@pytest.fixture(scope="module")
def rail_dir(tmp_path_factory):
    """A directory holding the docs' ``rail.py``; runs start from it with a relative path."""
    path = tmp_path_factory.mktemp("rail")
    (path / "rail.py").write_text(doc_env_code())
    return path


@pytest.fixture(scope="module")
def cli_run(cache_dir, rail_dir):
    """The docs' env trained from the command line, in its own process: 2 seeds under the gamma delay."""
    out = "runs/rail"  # relative, as a user types it
    p = subprocess.run([sys.executable, "-m", "d2ac_jax.train", "--env", "rail.py:make", "--delay", "gamma",
                        "--seeds", "2", "--total-steps", "360", "--out", out] + TINY,
                       cwd=rail_dir, env=sub_env(cache_dir, PYTHONPATH=REPO), capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    return str(rail_dir / out), p.stderr


def test_docs_env_trains_from_the_command_line(cli_run, rail_dir):
    out, err = cli_run
    cfg = config_lib.load_yaml(os.path.join(out, "config.yaml"))
    assert cfg.env == f"{rail_dir / 'rail.py'}:make"  # recorded absolute, for --resume from anywhere
    assert cfg.obs_delay == "gamma" and cfg.num_seeds == 2 and cfg.hidden == (16, 16)
    s = summary(out)
    assert s["finished"] is True and s["env_steps"] == 360
    evals = read_jsonl(os.path.join(out, "eval.jsonl"))
    assert {r["seed"] for r in evals} == {0, 1} and all(-20 * 4 <= r["return_mean"] <= 0 for r in evals)
    assert "d2ac on " in err and "rail.py:make" in err


def test_eval_lines_end_cleanly_and_name_the_seeds(cli_run):
    _, err = cli_run
    lines = [line for line in err.splitlines() if ": eval return " in line]
    assert len(lines) == 3  # env steps 40 (the warm-up's end, before any chunk), 200 and 360
    for line in lines:
        assert not line.rstrip().endswith(";"), line  # no dangling "; " before the first chunk's rates
        assert " over 2 seeds" in line, line
    assert "env steps/s" not in lines[0] and "env steps/s" in lines[-1]


def test_summary_has_numeric_mean_and_sem_of_the_last_evaluation(cli_run):
    out, _ = cli_run
    s = summary(out)
    evals = read_jsonl(os.path.join(out, "eval.jsonl"))
    last = [r["return_mean"] for r in evals if r["env_steps"] == max(e["env_steps"] for e in evals)]
    assert len(last) == 2
    assert s["eval_return_mean"] == pytest.approx(np.mean(last), abs=1e-9)
    assert s["eval_return_sem"] == pytest.approx(np.std(last, ddof=1) / np.sqrt(2), abs=1e-9)
    assert isinstance(s["eval_return"], str)  # the text stays, rounded
    assert s["eval_return"] == f"{np.mean(last):.1f} ± {np.std(last, ddof=1) / np.sqrt(2):.1f}"


def test_resume_from_another_directory(cli_run, tmp_path, monkeypatch):
    out, _ = cli_run
    monkeypatch.chdir(tmp_path)  # rail.py is not here: the run's config.yaml holds its absolute path
    rc, err = cli(["--resume", out, "--total-steps", 520])
    assert rc == 0, err
    s = summary(out)
    assert s["finished"] is True and s["env_steps"] == 520
    assert "resumed from env step 360" in err


def test_sweep_with_one_seed(cache_dir, rail_dir, tmp_path, monkeypatch):
    """A delay sweep of the docs' env; one seed: its lines and summary give no s.e.m."""
    monkeypatch.chdir(rail_dir)
    out = str(tmp_path / "sweep")
    rc, err = cli(["--env", "rail.py:make", "--delays", "gamma,constant:2", "--seeds", 1, "--total-steps", 200,
                   "--out", out] + TINY)
    assert rc == 0, err
    s = summary(out)
    assert set(s["eval_return_per_delay"]) == {"gamma", "constant:2"}
    for d in s["eval_return_per_delay"].values():
        assert d["sem"] is None and d["mean"] == d["per_seed"][0]
    assert s["eval_return_mean"] is None and s["eval_return_sem"] is None  # per delay, above
    lines = [line for line in err.splitlines() if ": eval return " in line]
    assert lines and all("±" not in line and line.endswith(("(1 seed)", "updates/s (all runs)")) for line in lines)


def test_module_factory_and_out_dir_name(tmp_path, monkeypatch, capsys):
    """``package.module:FACTORY`` (a class is a factory too); the default run directory is named after it."""
    monkeypatch.chdir(tmp_path)
    rc = main(["--env", "d2ac_jax.envs.toy:PointEnv", "--delay", "gamma", "--dry-run"])
    out = capsys.readouterr().out
    assert rc == 0
    assert yaml.safe_load(out)["env"] == "d2ac_jax.envs.toy:PointEnv"
    assert re.search(r"# run directory: runs/toy-PointEnv_d2ac_gamma_\d{8}-\d{6}", out), out


BAD_FACTORIES = {
    "raises.py": "def make():\n    raise RuntimeError('no licence for the simulator')\n",
    "not_env.py": "def make():\n    return 42\n",
    "zero_obs.py": "from d2ac_jax.envs.toy import PointEnv\n\nclass E(PointEnv):\n    _obs_size = 0\n\n"
                   "def make():\n    return E()\n",
    "no_action.py": "from d2ac_jax.envs.toy import PointEnv\n\nclass E(PointEnv):\n    action_size = None\n\n"
                    "def make():\n    return E()\n",
    "float_obs.py": "from d2ac_jax.envs.toy import PointEnv\n\nclass E(PointEnv):\n    _obs_size = 4.0\n\n"
                    "def make():\n    return E()\n",
    "broken.py": "import no_such_module_anywhere\n",
    "constant.py": "make = 3\n",
}
BAD_ENV = [
    ("missing.py:make", ("no such file", "missing.py")),
    ("raises.py:make", "make() raised RuntimeError: no licence for the simulator"),
    ("not_env.py:make", "make() returned int, not a brax.envs.Env"),
    ("zero_obs.py:make", "observation_size must be a positive integer, got 0"),
    ("float_obs.py:make", "observation_size must be a positive integer, got 4.0"),
    ("no_action.py:make", "action_size is missing"),
    ("raises.py:build", "has no 'build'"),
    ("broken.py:make", "ModuleNotFoundError"),
    ("constant.py:make", "not a function"),
    ("no_such_package.envs:make", "importing the module 'no_such_package.envs' failed"),
    ("d2ac_jax.envs.toy:nothing", "has no 'nothing'"),
    ("rail.py:", "bad env spec"),
    ("not-a-module:make", "neither a .py file nor a dotted module name"),
    ("cartpole", "unknown env 'cartpole'"),
]


@pytest.mark.parametrize("spec,fragment", BAD_ENV, ids=[s for s, _ in BAD_ENV])
def test_bad_env_exits_2_with_one_line(tmp_path, monkeypatch, spec, fragment):
    for name, text in BAD_FACTORIES.items():
        (tmp_path / name).write_text(text)
    monkeypatch.chdir(tmp_path)
    fragments = (fragment,) if isinstance(fragment, str) else fragment
    assert_one_line_error(*cli(["--env", spec] + TINY + ["--total-steps", 200]), *fragments)
    assert not os.path.exists(tmp_path / "runs")  # refused before anything was made


def test_algo_choices_are_the_config_algorithms():
    (algo,) = [a for a in build_parser()._actions if a.dest == "algo"]
    assert list(algo.choices) == list(config_lib.ALGORITHMS)


def test_renderable_needs_a_system_or_a_view(rail_dir):
    assert not registry.renderable(f"{rail_dir / 'rail.py'}:make")  # pure JAX, nothing to draw
    assert registry.renderable("d2ac_jax.envs.pendulum:PendulumEnv")  # poses a model (view)
    assert registry.renderable("hopper") and not registry.renderable("point")


def test_spec_forms():
    assert registry.absolute_env_spec("hopper") == "hopper"
    assert registry.absolute_env_spec("a/b.py:make") == os.path.abspath("a/b.py") + ":make"
    assert registry.absolute_env_spec("pkg.mod:make") == "pkg.mod:make"
    assert registry.env_label("/x/y/rail.py:make") == "rail-make" and registry.env_label("pkg.mod:f") == "mod-f"
    with pytest.raises(config_lib.ConfigError, match="env: bad env spec"):
        config_lib.TrainConfig(env=":make")


def test_extending_commands_validate(rail_dir, monkeypatch, capsys):
    """docs/EXTENDING.md's shell lines, run in a directory holding its rail.py: the train commands
    through --dry-run (full validation, no training), the printf that writes a delay file as is."""
    monkeypatch.chdir(rail_dir)
    lines = [line.strip() for b in re.findall(r"```bash\n(.*?)```", EXTENDING, re.S) for line in b.splitlines()]
    trains = 0
    for line in lines:
        if line.startswith("printf "):
            subprocess.run(["bash", "-c", line], check=True)
        elif line.startswith(".venv/bin/python -m d2ac_jax.train"):
            args = shlex.split(line)[3:]
            rc = main(args + ([] if "--dry-run" in args else ["--dry-run"]))
            out = capsys.readouterr()
            assert rc == 0, (line, out.err)
            assert "# SDR window" in out.out
            trains += 1
    assert trains == 2


def test_progress_bar_fits_80_columns_in_a_run(cli_run, cache_dir, tmp_path, monkeypatch):
    """The run's own bar, on a terminal of COLUMNS=80 (the CLI run's config again: its program is cached)."""
    import io

    from rich.console import Console

    from d2ac_jax.train import train

    monkeypatch.setenv("COLUMNS", "80")
    buf = io.StringIO()
    console = Console(file=buf, force_terminal=True, color_system=None, soft_wrap=True)
    cfg = config_lib.load_yaml(os.path.join(cli_run[0], "config.yaml"))
    assert train(cfg, str(tmp_path / "run"), tensorboard=False, console=console) == 0
    shown = re.sub(r"\x1b\[[0-9;?]*[a-zA-Z]", "", buf.getvalue())
    # (another test may have resumed that run to a longer total: its config.yaml says which)
    bars = [line for frame in shown.split("\r") for line in frame.splitlines() if f"/{cfg.total_steps} " in line]
    assert bars, shown[-2000:]
    assert all(len(line) <= 80 for line in bars), [line for line in bars if len(line) > 80]
    # The last frame: a bar of at least MIN_BAR cells, the counts and the eval return.
    assert re.search(rf"[━╸]{{10,}} +{cfg.total_steps}/{cfg.total_steps} ", bars[-1]) and "eval -" in bars[-1], bars[-1]


def test_eval_summary_of_one_seed_has_no_sem():
    from d2ac_jax.train import _eval_summary

    one = _eval_summary([-12.25], [{"seed": 0}])
    assert one["text"] == "-12.2" and one["mean"] == -12.25 and one["sem"] is None
    two = _eval_summary([-1.0, -3.0], [{"seed": 0}, {"seed": 1}])
    assert two["text"] == "-2.0 ± 1.0" and two["sem"] == pytest.approx(1.0)
