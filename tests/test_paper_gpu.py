"""experiments/paper_gpu.sh: the wrapper of one GPU command of the paper's comparisons."""

import os
import shutil
import subprocess
import sys
import tarfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "experiments", "paper_gpu.sh")
PAPER = os.path.join(ROOT, "results", "paper")


def _run(tmp_path, args, **env):
    env = {**os.environ, "PYTHON": sys.executable, "OUT": str(tmp_path / "out"), "RUNS": str(tmp_path / "runs"),
           "JAX_COMPILATION_CACHE_DIR": str(tmp_path / "jaxcache"), "JAX_PLATFORMS": "cpu", **env}
    return subprocess.run(["bash", SCRIPT, *args], env=env, capture_output=True, text=True, timeout=600)


def test_seeds_runs_from_results_and_starts_nothing_it_cannot_finish(tmp_path):
    runs = tmp_path / "runs"
    (runs / "walker2d_sac").mkdir(parents=True)  # a directory already there is kept as it is
    (runs / "walker2d_sac" / "mine").write_text("x")
    # The committed run directories but walker2d x dsac's, so that one program is left to start.
    source = tmp_path / "from"
    committed = sorted(d for d in os.listdir(PAPER) if os.path.isdir(os.path.join(PAPER, d)) and d != "walker2d_dsac")
    for name in committed:
        shutil.copytree(os.path.join(PAPER, name), source / name)
    proc = _run(tmp_path, ["--envs", "walker2d", "--algos", "dsac"], LIMIT="30", MINLEFT="480", FROM=str(source))
    assert proc.returncode == 3, proc.stdout + proc.stderr  # walker2d x dsac is left: 30 s < 480 s
    assert committed and set(committed) <= set(os.listdir(runs))
    assert sorted(os.listdir(runs / "walker2d_sac")) == ["mine"]
    for name in committed:
        if name != "walker2d_sac":
            assert sorted(os.listdir(runs / name)) == sorted(os.listdir(source / name))
    assert not os.path.exists(runs / "walker2d_dsac")
    out = tmp_path / "out"
    assert not (out / "paper_runs.tgz").exists()
    log = (out / "paper_table.log").read_text()
    assert "runs left" in log and "exit code 3" in log and "nothing packed" in log
    # Without a `--`, the paper runs' own training flags follow paper_table.py's.
    command = next(line for line in (runs / "RESULTS.md").read_text().splitlines() if line.startswith("Command:"))
    assert command.endswith("--envs walker2d --algos dsac -- --num-envs 256 --set updates_per_step=13 "
                            "--total-steps 4000000 --set log_every=256000 --eval-every 500000")
    assert "jax" in (out / "device.txt").read_text()


@pytest.mark.slow
def test_packs_the_run_directories_it_wrote_without_checkpoints(tmp_path):
    (tmp_path / "empty").mkdir()
    proc = _run(tmp_path, ["--quick", "--"], LIMIT="600", MINLEFT="0", FROM=str(tmp_path / "empty"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    runs = tmp_path / "runs"
    assert (runs / "point_d2ac" / "checkpoints").is_dir()  # kept on the machine for a resume
    with tarfile.open(tmp_path / "out" / "paper_runs.tgz") as tar:
        names = tar.getnames()
    assert {n.split("/")[0] for n in names} == {"point_d2ac", "point_sac"}
    assert not any("checkpoints" in n for n in names)
    assert {"point_d2ac/eval.csv", "point_sac/summary.json"} <= set(names)
