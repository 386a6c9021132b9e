"""TrainConfig: config files, validation messages, --set parsing and the SDR window."""

import glob
import itertools
import os

import pytest
import yaml

from d2ac_jax import config as config_lib
from d2ac_jax import delays
from d2ac_jax.config import ConfigError, TrainConfig
from d2ac_jax.envs.registry import ENV_NAMES

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG_FILES = sorted(glob.glob(os.path.join(REPO, "configs", "*.yaml")))


def test_config_files_exist():
    names = {os.path.basename(p) for p in CONFIG_FILES}
    assert {"quickstart.yaml", "hopper.yaml"} <= names, names


@pytest.mark.parametrize("path", CONFIG_FILES, ids=os.path.basename)
def test_every_config_file_loads_and_validates(path):
    with open(path) as f:
        raw = yaml.safe_load(f)
    cfg = config_lib.load_yaml(path)
    assert isinstance(cfg, TrainConfig)
    assert cfg.env in ENV_NAMES
    # Every key of the file arrived in the config unchanged (no silent drop or default).
    for key, value in raw.items():
        got = getattr(cfg, key)
        want = tuple(value) if isinstance(value, list) else value
        assert got == want, (key, got, want)
    # The learner part validates too (a file must not only be parsed).
    agent = cfg.agent(obs_size=3, action_size=2)
    assert agent.hidden == cfg.hidden and agent.algo == cfg.algo
    # A config named after an env trains that env; the quickstart is the toy point env.
    stem = os.path.splitext(os.path.basename(path))[0]
    if stem in ENV_NAMES:
        assert cfg.env == stem
    if stem == "quickstart":
        assert cfg.env == "point"
    # Round trip through the dict a run directory stores.
    assert config_lib.from_dict(cfg.to_dict()) == cfg


def _error(match, **values):
    with pytest.raises(ConfigError, match=match) as e:
        TrainConfig(**values)
    return str(e.value)


def test_defaults_are_valid():
    cfg = TrainConfig()
    assert cfg.algo == "d2ac" and cfg.window == 1


def test_unknown_keys_are_named():
    with pytest.raises(ConfigError, match="unknown config key.*bogus_key"):
        config_lib.from_dict({"bogus_key": 1, "batch_size": 8})
    with pytest.raises(ConfigError, match="hiden"):
        config_lib.apply_overrides(TrainConfig(), ["hiden=[8]"])


def test_unknown_key_in_file_names_file_and_key(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("env: point\nlearning_rate: 0.1\n")
    with pytest.raises(ConfigError) as e:
        config_lib.load_yaml(str(path))
    assert "learning_rate" in str(e.value) and str(path) in str(e.value)


@pytest.mark.parametrize("text,match", [
    (None, "cannot read config file"),  # no file at all
    ("env: [point\n", "not valid YAML"),
    ("- env\n- point\n", "expected a mapping"),
    ("env: point\nbatch_size: lots\n", "batch_size"),
])
def test_bad_files(tmp_path, text, match):
    path = tmp_path / "config.yaml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        config_lib.load_yaml(str(path))


def test_empty_file_is_an_error(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("# only a comment\n")
    with pytest.raises(config_lib.ConfigError, match="empty"):
        config_lib.load_yaml(str(empty))


@pytest.mark.parametrize("key,value", [
    ("num_envs", "4"),
    ("num_envs", 4.0),
    ("num_envs", True),
    ("batch_size", None),
    ("critic_lr", "fast"),
    ("critic_lr", float("nan")),
    ("gamma", float("inf")),
    ("hidden", "64,64"),
    ("hidden", (64, 6.5)),
    ("eval_undelayed", 1),
    ("env", 3),
    ("target_entropy", "low"), ("eval_slots", 1.5),
])
def test_wrong_types_are_named(key, value):
    msg = _error(key, **{key: value})
    assert msg.startswith(f"{key}:"), msg


def test_int_for_float_and_list_for_tuple_are_accepted():
    cfg = TrainConfig(critic_lr=1, hidden=[8, 4], target_entropy=-2)
    assert cfg.critic_lr == 1.0 and isinstance(cfg.critic_lr, float)
    assert cfg.hidden == (8, 4)
    assert cfg.target_entropy == -2.0


@pytest.mark.parametrize("key,value", [
    ("critic_lr", -1e-4), ("policy_lr", 0.0), ("alpha_lr", -3e-4),
    ("num_envs", 0), ("batch_size", -1), ("total_steps", 0), ("buffer_size", -5),
    ("warmup_steps", -1), ("seed", -1), ("num_seeds", 0), ("eval_every", 0), ("eval_episodes", 0),
    ("log_every", -10), ("checkpoint_every", 0), ("keep_checkpoints", 0), ("updates_per_step", 0),
    ("episode_length", 0), ("policy_delay", 0), ("td_bound", -1.0), ("loss_stabiliser", -0.1),
    ("gamma", 1.0), ("gamma", -0.1), ("tau", 0.0), ("tau", 1.5), ("hidden", ()), ("hidden", (64, 0)),
    ("activation", "sigmoidish"), ("eval_slots", 0),
])
def test_impossible_values_are_named(key, value):
    msg = _error(key, **{key: value})
    assert msg.startswith(f"{key}:"), msg


def test_batch_larger_than_buffer():
    msg = _error("batch_size", batch_size=512, buffer_size=500, num_envs=4, warmup_steps=100)
    assert "512" in msg and "500" in msg
    TrainConfig(batch_size=500, buffer_size=500, num_envs=4, warmup_steps=100)  # equal is fine


def test_buffer_less_than_one_row():
    _error("buffer_size", buffer_size=10, num_envs=20, batch_size=4, warmup_steps=0)


def test_warmup_larger_than_buffer():
    _error("warmup_steps", warmup_steps=2000, buffer_size=1000, batch_size=4)


def test_sdr_window_longer_than_buffer():
    # uniform: max delay 13 -> window 14 rows; 13 rows of 4 envs do not hold one window.
    kw = dict(algo="d2ac", obs_delay="uniform", num_envs=4, batch_size=8, warmup_steps=0)
    msg = _error("buffer_size", buffer_size=52, **kw)
    assert "window of 14" in msg
    assert TrainConfig(buffer_size=56, **kw).window == 14  # 14 rows: exactly one window
    # Without SDR the window is one transition, so the same buffer is fine.
    assert TrainConfig(buffer_size=52, **{**kw, "algo": "dsac"}).window == 1


@pytest.mark.parametrize("key", ["obs_delay", "action_delay"])
@pytest.mark.parametrize("spec", ["gama", "constant:-1", "constant:x", "file:/no/such/file.txt", "", "5"])
def test_bad_delay_specs_are_named(key, spec):
    msg = _error(key, **{key: spec})
    assert msg.startswith(f"{key}:"), msg


def test_bad_env_and_algo():
    assert "hopper" in _error("env", env="cartpole")
    assert "d2ac" in _error("algo", algo="ppo")


def test_agent_config_validation_names_key():
    with pytest.raises(ConfigError, match="^algo:"):
        config_lib.AgentConfig(obs_size=3, action_size=1, algo="td3")
    with pytest.raises(ConfigError, match="^obs_size:"):
        config_lib.AgentConfig(obs_size=0, action_size=1)


def test_set_parsing():
    cfg = config_lib.apply_overrides(TrainConfig(), [
        "batch_size=64", "critic_lr=0.003", "policy_lr=1e-3", "alpha_lr=2E-4", "hidden=[16, 8]",
        "gamma=.9", "eval_undelayed=true", "target_entropy=-1.5", "obs_delay=constant:3", "env=point",
        " num_envs = 2 ",
    ])
    assert cfg.batch_size == 64 and type(cfg.batch_size) is int
    assert cfg.critic_lr == 0.003 and cfg.policy_lr == 1e-3 and cfg.alpha_lr == 2e-4
    assert all(type(v) is float for v in (cfg.critic_lr, cfg.policy_lr, cfg.alpha_lr, cfg.gamma))
    assert cfg.hidden == (16, 8)
    assert cfg.gamma == 0.9
    assert cfg.eval_undelayed is True
    assert cfg.target_entropy == -1.5
    assert cfg.obs_delay == "constant:3"
    assert cfg.env == "point" and cfg.num_envs == 2
    # Later overrides win; null restores an optional key.
    cfg2 = config_lib.apply_overrides(cfg, ["batch_size=32", "batch_size=16", "target_entropy=null"])
    assert cfg2.batch_size == 16 and cfg2.target_entropy is None
    # The base config is untouched (frozen dataclass).
    assert cfg.batch_size == 64


@pytest.mark.parametrize("item,match", [
    ("batch_size", "key=value"),
    ("=3", "key=value"),
    ("hidden=[16,", "hidden"),
    ("batch_size=sixty", "batch_size"),
    ("batch_size=1e3", "batch_size"),  # a float is not an int
    ("hidden=16", "hidden"),
    ("nonsense=1", "nonsense"),
])
def test_bad_set_items(item, match):
    with pytest.raises(ConfigError, match=match):
        config_lib.apply_overrides(TrainConfig(), [item])


SPECS = ["none", "gamma", "uniform", "double_gaussian", "constant:0", "constant:4"]


@pytest.mark.parametrize("algo", sorted(config_lib.ALGORITHMS))
def test_window(algo):
    sdr = algo in ("d2ac", "sac_sdr")
    for obs, act in itertools.product(SPECS, SPECS[:4]):
        cfg = TrainConfig(algo=algo, obs_delay=obs, action_delay=act)
        # Largest delay with positive mass, read off the pmf itself.
        max_obs = max(i for i, p in enumerate(delays.get(obs).pmf) if p > 0)
        max_act = max(i for i, p in enumerate(delays.get(act).pmf) if p > 0)
        want = max_obs + max_act + 1 if sdr else 1
        if algo == "bpql":  # BPQL's aligned critic looks d = round(mean total delay) steps ahead
            mean = sum(i * p for i, p in enumerate(delays.get(obs).pmf)) + sum(
                i * p for i, p in enumerate(delays.get(act).pmf))
            want = int(round(mean)) + 1
        assert cfg.window == want, (algo, obs, act)
        assert len(cfg.target_pmf) == want
        assert abs(sum(cfg.target_pmf) - 1.0) < 1e-9
        assert cfg.warmup_iterations >= cfg.window


def test_window_known_values():
    assert TrainConfig(obs_delay="uniform").window == 14
    assert TrainConfig(obs_delay="gamma").window == 7
    assert TrainConfig(obs_delay="gamma", action_delay="double_gaussian").window == 17
    assert TrainConfig(obs_delay="constant:3", action_delay="constant:2", algo="sac_sdr").window == 6
    assert TrainConfig(obs_delay="uniform", algo="sac").window == 1


def test_window_from_delay_file(tmp_path):
    path = tmp_path / "delays.txt"
    path.write_text("# measured\n" + "\n".join(["2"] * 50 + ["5"] * 50) + "\n")
    cfg = TrainConfig(obs_delay=f"file:{path}")
    assert cfg.window == 6
    assert cfg.target_pmf[2] == pytest.approx(0.5) and cfg.target_pmf[5] == pytest.approx(0.5)


def test_warmup_iterations_cover_a_window():
    cfg = TrainConfig(obs_delay="uniform", warmup_steps=0, num_envs=4, buffer_size=1000, batch_size=8)
    assert cfg.warmup_iterations == 14
    cfg = TrainConfig(warmup_steps=1001, num_envs=10)
    assert cfg.warmup_iterations == 101


def test_exponent_floats_in_files_and_overrides(tmp_path):
    """``1e-4`` (no dot) is a float, as in Python, not the YAML 1.1 string '1e-4'."""
    path = tmp_path / "c.yaml"
    path.write_text("critic_lr: 1e-4\npolicy_lr: 3.0e-4\nalpha_lr: 5E-5\nenv: point\n")
    cfg = config_lib.load_yaml(str(path))
    assert (cfg.critic_lr, cfg.policy_lr, cfg.alpha_lr) == (1e-4, 3e-4, 5e-5)
    cfg = config_lib.apply_overrides(cfg, ["tau=1e-2", "target_entropy=-1e0", "obs_delay=constant:2"])
    assert cfg.tau == 0.01 and cfg.target_entropy == -1.0 and cfg.obs_delay == "constant:2"
    # A string key still gets strings: 1e3 as a delay spec is not a number in disguise.
    with pytest.raises(ConfigError, match="^obs_delay:"):
        config_lib.apply_overrides(cfg, ["obs_delay=1e3"])


def test_yaml_error_is_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("env: point\nhidden: [64,\n")
    with pytest.raises(ConfigError) as e:
        config_lib.load_yaml(str(bad))
    assert "\n" not in str(e.value) and "not valid YAML" in str(e.value)


def test_a_run_config_without_the_newer_keys_reads_them_as_the_paper(tmp_path):
    """A run's config.yaml written before a key existed lacks it; the code of that time trained the
    paper's target and input, so resuming it must not rebuild today's defaults (the in-flight input
    adds history to the networks, which the saved checkpoint lacks). A user's own config file
    gets today's defaults."""
    from d2ac_jax import train
    from d2ac_jax.config import PAPER_SDR, load_run_config

    saved = TrainConfig(env="point", obs_delay="uniform", num_envs=4, buffer_size=1000, batch_size=8,
                        warmup_steps=20, sdr_input="obs", sdr_law="send")
    old = {k: v for k, v in saved.to_dict().items() if k not in PAPER_SDR}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(old))
    run = load_run_config(str(tmp_path / "config.yaml"))
    assert run == saved and run.history_size == 0
    assert config_lib.load_yaml(str(tmp_path / "config.yaml")).sdr_input == "in_flight"
    args = train.build_parser().parse_args(["--resume", str(tmp_path)])
    assert train.resolve_config(args) == saved
