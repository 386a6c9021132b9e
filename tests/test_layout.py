"""CPU-sized layouts (d2ac_jax/layout.py) and their hook in the trainer's config resolution.

No test here compiles anything: the layout is chosen before the run is built,
and ``--dry-run`` prints it.
"""

import os

import pytest
import yaml

from d2ac_jax import layout, train
from d2ac_jax.config import TrainConfig, load_yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REACHER = os.path.join(REPO, "configs", "reacher.yaml")
LAYOUT = set(layout.LAYOUT_KEYS) | {"buffer_size"}


def resolve(argv, platform="cpu", monkeypatch=None):
    """``(config, stderr note or None)`` as ``python -m d2ac_jax.train ARGV`` resolves it on ``platform``."""
    monkeypatch.setattr(layout, "current_platform", lambda: platform)
    return train.resolve_config(train.build_parser().parse_args(argv))


@pytest.fixture
def on(monkeypatch, capsys):
    def run(argv, platform="cpu"):
        cfg = resolve(argv, platform, monkeypatch)
        return cfg, capsys.readouterr().err

    return run


def test_gpu_config_on_cpu_gets_the_cpu_layout(on):
    cfg, err = on(["--env", "reacher", "--delay", "gamma", "--seeds", "8"])
    official = load_yaml(REACHER)
    # Worked by hand: 16 envs at the official ~20.1 env steps per update -> 1 update per vector
    # step; 1e5 env steps in 20 chunks of whole vector steps (5000 -> 313 x 16 = 5008).
    assert (cfg.num_envs, cfg.updates_per_step, cfg.total_steps) == (16, 1, 100_000)
    assert (cfg.log_every, cfg.eval_every, cfg.checkpoint_every) == (5008, 2 * 5008, 10 * 5008)
    assert cfg.buffer_size == 100_000 + 5008  # capped: a buffer that never fills samples the same rows
    # Everything else is the config file's (and the flags').
    for key, value in official.to_dict().items():
        if key not in LAYOUT | {"obs_delay", "num_seeds"}:
            assert cfg.to_dict()[key] == value, key
    assert (cfg.obs_delay, cfg.num_seeds) == ("gamma", 8)
    lines = [line for line in err.splitlines() if line.startswith("note:")]
    assert len(lines) == 1 and "CPU" in lines[0] and "20,000,000 env steps per seed" in lines[0]
    for text in ("num_envs=16", "updates_per_step=1", "total_steps=100,000", "log_every=5,008"):
        assert text in lines[0]


@pytest.mark.parametrize("platform", ["gpu", "tpu"])
def test_other_platforms_leave_the_config_alone(on, platform):
    cfg, err = on(["--env", "reacher", "--delay", "gamma"], platform)
    assert cfg == load_yaml(REACHER).replace(obs_delay="gamma")
    assert "note:" not in err


def test_flags_win(on):
    cfg, err = on(["--env", "reacher", "--num-envs", "64", "--total-steps", "30000", "--eval-every", "7000"])
    assert (cfg.num_envs, cfg.total_steps, cfg.eval_every) == (64, 30_000, 7000)
    # The rest follow: 64 / (256 / 13) = 3.25 -> 3 updates; 30000 / 20 = 1500 -> 1536 (24 x 64).
    assert (cfg.updates_per_step, cfg.log_every) == (3, 1536)
    assert "num_envs=" not in err and "total_steps=" not in err and "eval_every=" not in err


def test_set_wins(on):
    cfg, _ = on(["--env", "hopper", "--set", "updates_per_step=8", "--set", "log_every=4000",
                 "--set", "buffer_size=1000000", "--set", "checkpoint_every=2000000"])
    assert (cfg.updates_per_step, cfg.log_every, cfg.buffer_size, cfg.checkpoint_every) == (8, 4000, 10**6, 2 * 10**6)
    assert (cfg.num_envs, cfg.total_steps, cfg.eval_every) == (16, 100_000, 12_000)  # 10000 -> 3 chunks of 4000


def test_user_config_file_keys_win(on, tmp_path):
    own = tmp_path / "mine.yaml"
    official = yaml.safe_load(open(REACHER))
    own.write_text(yaml.safe_dump({**official, "total_steps": 300_000}))
    cfg, err = on(["--config", str(own)])
    # Their file names every layout key, so all of it is theirs: even the 2e7 env steps.
    assert cfg == load_yaml(str(own))
    assert "note:" not in err
    partial = tmp_path / "partial.yaml"
    partial.write_text(yaml.safe_dump({k: v for k, v in official.items() if k != "num_envs"}))
    cfg, err = on(["--config", str(partial)])
    assert cfg.num_envs == 16 and cfg.updates_per_step == official["updates_per_step"] == 13
    assert cfg.total_steps == 20_000_000
    assert "num_envs=16" in err


def test_cpu_sized_configs_are_left_alone(on):
    cfg, err = on(["--env", "pendulum", "--delay", "gamma"])
    assert cfg == load_yaml(os.path.join(REPO, "configs", "pendulum.yaml")).replace(obs_delay="gamma")
    assert "note:" not in err


def test_resume_keeps_the_runs_layout(on, tmp_path):
    saved = load_yaml(REACHER)
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(saved.to_dict()))
    cfg, err = on(["--resume", str(tmp_path)])
    assert cfg == saved and "note:" not in err


def test_pure_function_and_platform_detection(monkeypatch):
    gpu = TrainConfig(env="hopper", num_envs=4096, updates_per_step=204, total_steps=20_000_000)
    cfg, note = layout.fit_platform(gpu, set(layout.LAYOUT_KEYS), "cpu")
    assert cfg is gpu and note is None  # every layout key chosen (and the buffer fills in 2e7 steps)
    cfg, note = layout.fit_platform(gpu, (), "cpu")
    assert (cfg.num_envs, cfg.updates_per_step, cfg.total_steps) == (16, 1, 100_000) and note.startswith("note:")
    assert layout.fit_platform(gpu, (), "gpu") == (gpu, None)
    monkeypatch.setenv("JAX_PLATFORMS", "cuda,cpu")
    assert layout.current_platform() == "gpu"
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    assert layout.current_platform() == "cpu"


def test_dry_run_shows_the_cpu_layout(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(layout, "current_platform", lambda: "cpu")
    code = train.main(["--env", "reacher", "--delay", "gamma", "--seeds", "8", "--dry-run",
                       "--out", str(tmp_path / "run")])
    out, err = capsys.readouterr()
    assert code == 0
    shown = yaml.safe_load(out)  # the resolved config, then '#' lines
    assert (shown["num_envs"], shown["updates_per_step"], shown["total_steps"]) == (16, 1, 100_000)
    assert "iterations of 16 env steps and 1 updates" in out
    assert sum(line.startswith("note: the devices are CPUs") for line in err.splitlines()) == 1


def test_the_note_says_which_limit_the_layout_is_over(on, tmp_path):
    """A config of more envs than a CPU takes is "GPU-sized"; one of few envs (reacher's 256, the
    defaults' 20 when an env has no config) is only too long."""
    wide = tmp_path / "wide.yaml"
    wide.write_text(yaml.safe_dump({"env": "reacher", "num_envs": 4096, "updates_per_step": 204}))
    _, err = on(["--config", str(wide)])
    assert "the config's layout is GPU-sized (4096 envs x 204 updates per vector step, over 256 envs;" in err
    _, err = on(["--env", "reacher"])
    assert "GPU-sized" not in err
    assert "the config's layout is too long for a CPU (20,000,000 env steps per seed, over 2,000,000)" in err
    _, err = on(["--env", "point"])  # no configs/point.yaml: TrainConfig's defaults
    assert "GPU-sized" not in err and "20 envs" not in err
    assert "the default layout is too long for a CPU (20,000,000 env steps per seed, over 2,000,000)" in err
