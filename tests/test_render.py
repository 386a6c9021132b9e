"""``python -m d2ac_jax.render``: one episode of a trained policy in brax's HTML viewer.

The checkpoint comes from a real (tiny) reacher run of the trainer, made once
per module; the page's embedded trajectory is checked against an episode
stepped by hand with the trainer's own env and policy.
"""

import base64
import contextlib
import hashlib
import html.parser as html_parser
import io
import json
import os
import re
import shutil
import subprocess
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
    assert "has no brax System" in _one_error_line(capsys.readouterr().err)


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
    params = jax.tree.map(lambda x: x[seed], trainer.agent.acting_params(state.agent))
    env, table = trainer.env.env, trainer.delay_table
    s = env.reset(jax.random.PRNGKey(episode_seed), table.obs_pmf[0], table.action_pmf[0], table.history_used[0])
    step, act = jax.jit(env.step), jax.jit(trainer.agent.act_deterministic)
    positions, rewards = [np.asarray(read(s.pipeline_state))], []
    while True:
        action = act(params, s.obs[None], history=s.info["action_history"][None],
                     in_flight=s.info["in_flight"][None])[0]
        s = step(s, action)
        positions.append(np.asarray(read(s.pipeline_state)))
        rewards.append(float(s.reward))
        if s.done > 0:
            return np.stack(positions), np.asarray(rewards)


def _pendulum_run(tmp_path_factory, name: str, extra=()) -> str:
    """A run directory as the trainer leaves it, its checkpoint taken right after the warm-up.

    Built from the trainer's own init and Checkpointer, not a training chunk: the chunk's
    compile would cost the suite 20 s; the reacher test below renders a trained run.
    """
    from d2ac_jax.checkpoint import Checkpointer
    from d2ac_jax.sweep import make_sweep
    from d2ac_jax.trainer import make_train

    out = str(tmp_path_factory.mktemp("render") / name)
    cfg = train.resolve_config(train.build_parser().parse_args(PENDULUM + list(extra)))
    os.makedirs(out)
    with open(os.path.join(out, "config.yaml"), "w") as f:
        yaml.safe_dump(cfg.to_dict(), f)
    sweep = make_sweep(make_train(cfg), cfg.num_seeds, train.Schedule.of(cfg).chunk_iterations)
    state = sweep.init(sweep.run_keys(cfg.seed))
    Checkpointer(os.path.join(out, "checkpoints")).save(int(state.env_steps[0]), state, {"config": cfg.to_dict()})
    return out


@pytest.fixture(scope="module")
def pendulum_run(tmp_path_factory):
    return _pendulum_run(tmp_path_factory, "tiny_pendulum")


def test_a_policy_with_in_flight_inputs_and_normalised_observations_renders(tmp_path_factory, tmp_path):
    """``sdr_input: in_flight`` and ``obs_norm: true`` (statistics of the warm-up): the page's
    episode is the one stepped by hand with the policy's own inputs."""
    run = _pendulum_run(tmp_path_factory, "pendulum_in_flight",
                        ["--set", "sdr_input=in_flight", "--set", "obs_norm=true"])
    out = tmp_path / "page.html"
    assert render.main([run, "--seed", "0", "--episode-seed", "1", "-o", str(out)]) == 0
    theta, _ = _by_hand(run, seed=0, episode_seed=1, read=lambda p: p[0])
    frames = _embedded(out.read_text())["states"]["x"]
    want = np.stack([np.cos(theta / 2), 0 * theta, np.sin(theta / 2), 0 * theta], axis=1)
    np.testing.assert_allclose(np.array([f["rot"][0] for f in frames]), want, atol=1e-5)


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



# --- The page is self-contained: nothing fetched, every module in the import map, drawn offline. ---

BRAX_DIR = os.path.dirname(__import__("brax").__file__)
ASSETS = os.path.join(os.path.dirname(render.__file__), "viewer_assets")
# A module specifier after `from`, a bare `import`, or `import(`: what a browser would resolve.
IMPORTS = re.compile(r"""(?:^|[;\s}])(?:import|export)\b[^'"]*?\bfrom\s*(['"])(.+?)\1|\bimport\s*\(?\s*(['"])(.+?)\3""")


def _specifiers(js: str) -> set:
    return {m.group(2) or m.group(4) for m in IMPORTS.finditer(js)}


class _Tags(html_parser.HTMLParser):
    """Every start tag's attributes and every script's type and text."""

    def __init__(self):
        super().__init__()
        self.attrs, self.scripts, self._in = [], [], None

    def handle_starttag(self, tag, attrs):
        self.attrs.append((tag, dict(attrs)))
        if tag == "script":
            self._in = [dict(attrs).get("type", ""), ""]

    def handle_data(self, data):
        if self._in is not None:
            self._in[1] += data

    def handle_endtag(self, tag):
        if tag == "script" and self._in is not None:
            self.scripts.append(tuple(self._in))
            self._in = None


@pytest.fixture(scope="module")
def pendulum_page(pendulum_run, tmp_path_factory):
    """``(path, text, tags)`` of the page render writes for the pendulum run."""
    out = tmp_path_factory.mktemp("page") / "pendulum.html"
    with contextlib.redirect_stdout(io.StringIO()):
        assert render.main([pendulum_run, "-o", str(out)]) == 0
    text = out.read_text()
    tags = _Tags()
    tags.feed(text)
    return out, text, tags


def _modules(tags) -> dict:
    """The page's import map, each data: URL decoded: ``{specifier: JS source}``."""
    (imap,) = [json.loads(body) for kind, body in tags.scripts if kind == "importmap"]
    out = {}
    for spec, url in imap["imports"].items():
        head, _, data = url.partition(",")
        assert head == "data:text/javascript;base64", (spec, head)
        out[spec] = base64.b64decode(data).decode()
    return out


def _is_local(url: str) -> bool:
    """A URL a browser resolves without the network: inline data, a fragment, nothing."""
    return url == "" or url.startswith(("data:", "#"))


def test_page_references_no_network_url(pendulum_page):
    _, text, tags = pendulum_page
    for tag, attrs in tags.attrs:
        for name in ("src", "href", "srcset", "data", "action"):
            assert _is_local(attrs.get(name, "")), (tag, name, attrs[name])
    modules = _modules(tags)
    inline = [body for kind, body in tags.scripts if kind == "module"]
    assert inline and all(_is_local(spec) or spec in modules for js in inline for spec in _specifiers(js))
    for spec, js in modules.items():
        for used in _specifiers(js):
            assert not re.match(r"(?:[a-z][a-z0-9+.-]*:)?//", used), (spec, used)
    # The CDN hosts brax's template names appear nowhere (the vendored scripts do not name them either).
    for host in ("unpkg.com", "cdn.jsdelivr.net", "//cdn"):
        assert host not in text
    # Two classic scripts, inlined byte for byte in the template's order; the system JSON still rides along.
    classic = [body.strip("\n") for kind, body in tags.scripts if kind == ""]
    with open(os.path.join(ASSETS, "es-module-shims-1.6.3", "es-module-shims.js")) as f:
        assert classic[0] == f.read().strip("\n")
    with open(os.path.join(ASSETS, "pako-2.1.0", "pako.min.js")) as f:
        assert classic[1] == f.read().strip("\n")
    assert len(_embedded(text)["states"]["x"]) >= 16
    # Each bundled component's licence text rides in the page.
    for name in ("Guy Bedford", "Vitaly Puzrin", "Jean-loup Gailly", "three.js authors", "George Michael Brower",
                 "Apache License"):
        assert name in text.split("</head>")[0], name


def test_every_import_resolves_in_the_import_map(pendulum_page):
    """Starting from the page's module script, every import is a key of the import map, and each key is
    reached: the map holds exactly the modules the viewer loads, as their packages ship them."""
    _, _, tags = pendulum_page
    modules = _modules(tags)
    (entry,) = [body for kind, body in tags.scripts if kind == "module"]
    seen, todo = set(), sorted(_specifiers(entry))
    while todo:
        spec = todo.pop()
        assert spec in modules, f"{spec!r} is imported but not in the import map"
        if spec not in seen:
            seen.add(spec)
            todo += sorted(_specifiers(modules[spec]))
    assert seen == set(modules)
    assert {"three", "three/addons/controls/OrbitControls.js", "lilgui", "viewer"} <= seen
    # brax's modules are the installed wheel's, their "./X.js" imports renamed; the others the vendored files.
    js_dir = os.path.join(BRAX_DIR, "visualizer", "js")
    for name in os.listdir(js_dir):
        spec = "viewer" if name == "viewer.js" else "brax-viewer/" + name
        with open(os.path.join(js_dir, name)) as f:
            assert modules[spec].replace("'brax-viewer/", "'./") == f.read(), name
    with open(os.path.join(ASSETS, "three-0.150.1", "three.module.js")) as f:
        assert modules["three"] == f.read()


def test_vendored_files_are_what_braxs_template_names():
    """Every package@version the brax template fetches is vendored with its licence; the files match
    the README's checksums, and the brax files the installed wheel's."""
    with open(os.path.join(BRAX_DIR, "visualizer", "index.html")) as f:
        template = f.read()
    wanted = set(re.findall(r"https://[^\"]*?/(es-module-shims|three|pako|lil-gui)@([\d.]+)/", template))
    assert {name for name, _ in wanted} == {"es-module-shims", "three", "pako", "lil-gui"}
    wanted.add(("brax", __import__("brax").__version__))
    assert {tuple(d.rsplit("-", 1)) for d in os.listdir(ASSETS) if os.path.isdir(os.path.join(ASSETS, d))} == wanted
    for name, version in wanted:
        assert any(f.startswith("LICENSE") for f in os.listdir(os.path.join(ASSETS, f"{name}-{version}")))
    with open(os.path.join(ASSETS, "README.md")) as f:
        listed = dict(reversed(line.split()) for line in f.read().split("```")[1].split("\n") if line.strip())
    on_disk = {os.path.relpath(os.path.join(d, f), ASSETS) for d, _, fs in os.walk(ASSETS) for f in fs} - {"README.md"}
    assert set(listed) == on_disk
    for rel, digest in listed.items():
        with open(os.path.join(ASSETS, rel), "rb") as f:
            assert hashlib.sha256(f.read()).hexdigest() == digest, rel
    for name in os.listdir(os.path.join(BRAX_DIR, "visualizer", "js")):
        with open(os.path.join(BRAX_DIR, "visualizer", "js", name), "rb") as a, \
                open(os.path.join(ASSETS, "brax-0.14.2", name), "rb") as b:
            assert a.read() == b.read(), name


def test_a_brax_page_naming_other_versions_is_refused(pendulum_run, tmp_path, capsys, monkeypatch):
    from brax.io import html

    from d2ac_jax import viewer_page

    page = html.render_from_json("{}", height="85vh", colab=False, base_url=None)  # brax's page, CDNs and all
    for old, new, named in [("three@0.150.1", "three@0.160.0", "three@0.160.0"),
                            ("pako@2.1.0", "pako@2.1.1", "pako@2.1.1/dist/pako.min.js")]:
        with pytest.raises(viewer_page.ViewerPageError, match=re.escape(named)):
            viewer_page.self_contained(page.replace(old, new))
    assert "unpkg" not in viewer_page.self_contained(page)
    # Through the CLI: one line, exit 2, no page.
    monkeypatch.setattr(viewer_page, "BRAX_VERSION", "0.0.1")
    assert render.main([pendulum_run, "-o", str(tmp_path / "p.html")]) == 2
    assert "vendors the viewer scripts of brax 0.0.1" in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "p.html").exists()


def _browser():
    return next((b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)


def _shot(page, png):
    """``(rgb [H, W, 3] in 0..255, console lines)``: headless Chromium's 800 x 600 screenshot of ``page``
    from file://, every network request sent to a dead proxy."""
    import matplotlib.image

    run = subprocess.run([_browser(), "--headless", "--no-sandbox", "--enable-unsafe-swiftshader",
                          "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>",
                          "--enable-logging=stderr", "--v=0", f"--screenshot={png}", "--window-size=800,600",
                          "--virtual-time-budget=10000", page.as_uri()],
                         capture_output=True, text=True, timeout=120)
    assert png.exists(), run.stderr[-2000:]
    return matplotlib.image.imread(png)[..., :3] * 255, [line for line in run.stderr.splitlines() if "CONSOLE" in line]


def _rod_pixels(rgb) -> int:
    """Pixels of the pendulum rod's colour (MJCF rgba 0.8 0.3 0.2, shaded): red well above green and blue."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(np.sum((r - g > 60) & (r - b > 60)))


@pytest.mark.slow  # a headless browser, twice: about 25 s
@pytest.mark.skipif(_browser() is None, reason="no chromium to draw the page")
def test_headless_chromium_draws_the_page_offline(pendulum_page, tmp_path):
    """Offline, the page as written shows the viewer's canvas with the rod on it; brax's own page of
    the same system (its scripts on CDNs) shows neither, so the counts tell a drawn page from a blank one."""
    from brax.io import html

    from d2ac_jax.envs.pendulum import PendulumEnv

    path, _, _ = pendulum_page
    rgb, console = _shot(path, tmp_path / "page.png")
    assert not [line for line in console if "Uncaught" in line], console
    assert np.mean(rgb.min(axis=-1) < 250) > 0.5  # the canvas (grey sky) fills most of the window
    assert _rod_pixels(rgb) > 200

    cdn = tmp_path / "cdn.html"
    cdn.write_text(html.render(*PendulumEnv().view(np.zeros((3, 2))), height="85vh", colab=False))
    rgb, console = _shot(cdn, tmp_path / "cdn.png")
    assert any("pako is not defined" in line for line in console), console
    assert np.mean(rgb.min(axis=-1) < 250) < 0.05 and _rod_pixels(rgb) == 0
