import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

# The suite's programs are tiny, so LLVM's optimisation passes cost more than they save: at
# level 0, tests/test_trainer_schedule.py took 29 % less CPU time (78 s against 109 s; wall
# time 63 s against 76 s), and the whole suite 17.6 against 24.8 min. XLA's own HLO passes
# (fusion, layout) still run. D2AC_TEST_XLA_OPT=default tests what the trainer compiles by
# default, and a level already in XLA_FLAGS is kept; subprocesses inherit the choice.
XLA_FLAGS_AS_FOUND = os.environ.get("XLA_FLAGS", "")
if (os.environ.get("D2AC_TEST_XLA_OPT", "0") != "default"
        and "--xla_backend_optimization_level" not in XLA_FLAGS_AS_FOUND):
    os.environ["XLA_FLAGS"] = f"{XLA_FLAGS_AS_FOUND} --xla_backend_optimization_level=0".strip()

# The trainer keeps JAX's compilation cache (d2ac_jax/compile_cache.py), by default in the user's
# home: the suite's runs, in-process and in subprocesses, keep theirs in one temporary directory.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    import atexit
    import shutil
    import tempfile

    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="d2ac_test_xla_")
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], True)  # the process that made it

import pytest


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="run tests marked slow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: pass --runslow (make test-all)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def default_compile_env():
    """This process's environment with XLA_FLAGS as the suite found them: for a subprocess
    that should compile as `make train` does, without the suite's optimisation level."""
    return dict(os.environ, XLA_FLAGS=XLA_FLAGS_AS_FOUND)
