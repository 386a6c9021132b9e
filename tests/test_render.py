"""``python -m d2ac_jax.render``: one episode of a trained policy in brax's HTML viewer.

The checkpoint comes from a real (tiny) reacher run of the trainer, made once
per module; the page's embedded trajectory is checked against an episode
stepped by hand with the trainer's own env and policy.
"""

import base64
import json
import os
import re
import zlib

import jax
import numpy as np
import pytest
import yaml

from d2ac_jax import render, train

PENDULUM = ["--env", "pendulum", "--delay", "gamma", "--num-envs", "2", "--set", "hidden=[16]",
            "--set", "warmup_steps=40", "--set", "batch_size=8", "--set", "buffer_size=400",
            "--set", "episode_length=15", "--seeds", "2"]
TINY = ["--env", "reacher", "--delay", "gamma", "--num-envs", "2", "--total-steps", "150", "--set", "hidden=[16]",
        "--set", "warmup_steps=100", "--set", "log_every=50", "--set", "batch_size=8", "--set", "buffer_size=400",
        "--set", "episode_length=20", "--eval-every", "1000", "--set", "eval_episodes=2", "--no-tensorboard"]


def _one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def _embedded(page: str) -> dict:
    """The system + trajectory JSON brax's viewer carries in the page (base64 of zlib)."""
    b64 = re.search(r'var system = "([^"]+)"', page).group(1)
    return json.loads(zlib.decompress(base64.b64decode(b64)))


def test_bad_run_dir_is_one_line_exit_2(tmp_path, capsys):
    assert render.main([str(tmp_path / "nowhere"), "-o", str(tmp_path / "p.html")]) == 2
    assert "no such run directory" in _one_error_line(capsys.readouterr().err)
    assert render.main([str(tmp_path), "-o", str(tmp_path / "p.html")]) == 2  # a directory, but no run
    assert "no config.yaml" in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "p.html").exists()


def test_run_without_checkpoint_is_one_line_exit_2(tmp_path, capsys):
    cfg = train.resolve_config(train.build_parser().parse_args(TINY))
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict()))
    capsys.readouterr()  # resolve_config's layout note
    assert render.main([str(tmp_path), "-o", str(tmp_path / "p.html")]) == 2
    assert "no checkpoint" in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "checkpoints").exists()  # looking created nothing


@pytest.mark.parametrize("env", ["point", "counter"])
def test_pure_jax_envs_are_refused(tmp_path, capsys, env):
    from d2ac_jax.config import TrainConfig

    (tmp_path / "config.yaml").write_text(yaml.safe_dump(TrainConfig(env=env).to_dict()))
    assert render.main([str(tmp_path)]) == 2
    assert "no MuJoCo system" in _one_error_line(capsys.readouterr().err)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("render") / "tiny_reacher")
    assert train.main(TINY + ["--out", out]) == 0
    return out


def _by_hand(run_dir: str, seed: int, episode_seed: int, read=lambda p: p.x.pos):
    """One episode stepped in Python with the trainer's env and policy: (read(pipeline state) [T + 1, ...], rewards [T])."""
    from d2ac_jax import config as config_lib
    from d2ac_jax.checkpoint import Checkpointer
    from d2ac_jax.sweep import make_sweep
    from d2ac_jax.trainer import make_train

    cfg = config_lib.load_yaml(os.path.join(run_dir, "config.yaml"))
    trainer = make_train(cfg)
    sweep = make_sweep(trainer, cfg.num_seeds, 1)
    state, _ = Checkpointer(os.path.join(run_dir, "checkpoints")).restore(sweep.abstract_state(sweep.run_keys(cfg.seed)))
    params = jax.tree.map(lambda x: x[seed], state.agent.policy_params)
    env, table = trainer.env.env, trainer.delay_table
    s = env.reset(jax.random.PRNGKey(episode_seed), table.obs_pmf[0], table.action_pmf[0], table.history_used[0])
    step, act = jax.jit(env.step), jax.jit(trainer.agent.act_deterministic)
    positions, rewards = [np.asarray(read(s.pipeline_state))], []
    while True:
        action = act(params, s.obs[None], history=s.info["action_history"][None])[0]
        s = step(s, action)
        positions.append(np.asarray(read(s.pipeline_state)))
        rewards.append(float(s.reward))
        if s.done > 0:
            return np.stack(positions), np.asarray(rewards)


@pytest.fixture(scope="module")
def pendulum_run(tmp_path_factory):
    """A run directory as the trainer leaves it, its checkpoint taken right after the warm-up.

    Built from the trainer's own init and Checkpointer, not a training chunk: the chunk's
    compile would cost the suite 20 s; the reacher test below renders a trained run.
    """
    from d2ac_jax.checkpoint import Checkpointer
    from d2ac_jax.sweep import make_sweep
    from d2ac_jax.trainer import make_train

    out = str(tmp_path_factory.mktemp("render") / "tiny_pendulum")
    cfg = train.resolve_config(train.build_parser().parse_args(PENDULUM))
    os.makedirs(out)
    with open(os.path.join(out, "config.yaml"), "w") as f:
        yaml.safe_dump(cfg.to_dict(), f)
    sweep = make_sweep(make_train(cfg), cfg.num_seeds, train.Schedule.of(cfg).chunk_iterations)
    state = sweep.init(sweep.run_keys(cfg.seed))
    Checkpointer(os.path.join(out, "checkpoints")).save(int(state.env_steps[0]), state, {"config": cfg.to_dict()})
    return out


def test_pendulum_page_holds_the_episode_stepped_by_hand(pendulum_run, tmp_path, capsys):
    """Pure-JAX physics, cheap to compile: the page's rod angles are the hand-stepped episode's."""
    out = tmp_path / "pendulum.html"
    assert render.main([pendulum_run, "--seed", "1", "--episode-seed", "3", "-o", str(out)]) == 0
    page = out.read_text()
    theta, rewards = _by_hand(pendulum_run, seed=1, episode_seed=3, read=lambda p: p[0])
    frames = _embedded(page)["states"]["x"]
    # The reset state and one per agent step; the 15-step time limit plus the last observation's delay.
    assert len(frames) == len(theta) == len(rewards) + 1 and 15 <= len(rewards) <= 21
    # The rod turns by theta about y: quaternion (cos theta/2, 0, sin theta/2, 0).
    want = np.stack([np.cos(theta / 2), 0 * theta, np.sin(theta / 2), 0 * theta], axis=1)
    np.testing.assert_allclose(np.array([f["rot"][0] for f in frames]), want, atol=1e-5)
    title = re.search(r"<title>(.*)</title>", page).group(1)
    assert "tiny_pendulum" in title and "seed 1" in title and "obs delay gamma" in title
    assert f"return {rewards.sum():.2f} over {len(rewards)} agent steps" in title
    assert f"wrote {out}: seed 1" in capsys.readouterr().out

    assert render.main([pendulum_run, "--seed", "2"]) == 2
    assert "seeds 0..1" in _one_error_line(capsys.readouterr().err)


@pytest.mark.slow  # a real reacher run and three MJX programs: about a minute on 2 cores
def test_page_holds_the_episode_stepped_by_hand(tiny_run, tmp_path, capsys):
    out = tmp_path / "watch.html"
    assert render.main([tiny_run, "--seed", "0", "-o", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    page = out.read_text()
    positions, rewards = _by_hand(tiny_run, seed=0, episode_seed=0)
    frames = _embedded(page)["states"]["x"]
    # The reset state and one per agent step; the agent's episode outlasts the 20-step time
    # limit by the delay of the last observation (gamma: 0..6 steps).
    assert len(frames) == len(positions) and 20 <= len(rewards) <= 26
    np.testing.assert_allclose(np.array([f["pos"] for f in frames]), positions, atol=1e-5)
    title = re.search(r"<title>(.*)</title>", page).group(1)
    assert "tiny_reacher" in title and "obs delay gamma" in title
    assert f"return {rewards.sum():.2f} over {len(rewards)} agent steps" in title
    assert 'id="brax-viewer"' in page

