"""Test conventions: jit / no-jit variants, gradient checks, hypothesis profiles, opt-in float64."""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# The suite compiles far more than it runs (hundreds of small programs, each run a few times:
# measured with jax_log_compiles, ~90 % of the suite's time is tracing and compiling), so it asks
# XLA for LLVM's level-0 optimisation of the generated CPU code instead of the default: the same
# programs (no fast-math at any level) and results to float rounding (a sum can differ in its last
# bit), compiled faster. Measured on
# the whole suite (2 workers): 962 s at level 1, 875 s at level 0. The programs whose run time
# outweighs their compilation (the CNN's training, the soil fits) are compiled at the default level
# whatever the flags say (`iartec_jax.xla_options`): at level 0 alone they took 137 s more.
# IARTEC_TEST_XLA_FULL_OPT=1 tests with the default level users get. Subprocesses that tests start
# inherit the flags.
FAST_COMPILE_FLAGS = "--xla_backend_optimization_level=0"
if not os.environ.get("IARTEC_TEST_XLA_FULL_OPT") and "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + FAST_COMPILE_FLAGS).strip()

import jax  # noqa: E402  (after XLA_FLAGS: the backend reads them when it starts)
import logging  # noqa: E402

import mujoco  # noqa: E402

# MuJoCo C's warnings (e.g. "inertia matrix too close to singular" from a test's deliberately odd
# model) go to Python's log, which pytest shows beside a failing test, instead of MUJOCO_LOG.TXT in
# the working directory.
mujoco.set_mju_user_warning(lambda msg: logging.getLogger("mujoco").warning("MuJoCo: %s", msg))
import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402


def pytest_configure(config):
    """One persistent XLA compilation cache per test session, shared by the xdist workers and the
    subprocesses tests start (through the environment) and removed at the end: the suite compiles
    the same walker in many tests and processes. A cache reuses executables, never results."""
    if not hasattr(config, "workerinput") and "JAX_COMPILATION_CACHE_DIR" not in os.environ:
        config._iartec_jax_cache = tempfile.mkdtemp(prefix="iartec-test-xla-cache-")
        os.environ["JAX_COMPILATION_CACHE_DIR"] = config._iartec_jax_cache
        os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs",
                          float(os.environ.get("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")))


def pytest_unconfigure(config):
    d = getattr(config, "_iartec_jax_cache", None)
    if d:
        shutil.rmtree(d, ignore_errors=True)

settings.register_profile("ci", max_examples=15, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=50, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(params=["jit", "nojit"])
def maybe_jit(request):
    """Run a function jitted and not (like optax's / mjx's variants)."""
    if request.param == "jit":
        return jax.jit
    return lambda f, **kw: f


@contextlib.contextmanager
def enable_x64():
    """float64 only inside the block, for tests that need it (finite differences)."""
    prev = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", prev)


@pytest.fixture
def x64():
    with enable_x64():
        yield


#: the longest files (measured with --durations, 2026-12-24: 190 s down to 25 s), longest first:
#: scheduling only
LONGEST_FIRST = ("plan/test_navfn.py", "tune/test_mission_cost.py", "sim/test_mjx_rules.py", "plan/test_second_order.py",
                 # test_cluster.py after test_sim_cli.py: its one-process reference walks are that file's
                 "cli/test_sim_cli.py", "test_cluster.py", "soil/test_ptp.py", "soil/test_transport.py",
                 "tune/test_soil_id.py", "mission/test_loop.py", "soil/test_fit.py", "tune/test_lambda_gait.py",
                 "sim/test_crex.py", "cli/test_visual_cli.py", "sim/test_ptp_rollout.py", "sim/test_random_walks.py",
                 "sim/test_ptp_world.py", "classify/test_cnn.py", "vision/test_terrain.py", "vision/test_refine.py",
                 "cli/test_soil_cli.py", "sim/test_treesolve.py", "sim/test_walk.py")


def pytest_collection_modifyitems(session, config, items):
    """The longest files first (whole files go to one worker, `--dist loadfile`), so that the
    workers finish together; the others after them, in collection order, each file's tests in
    their own order."""
    rank = {f"tests/{f}": i for i, f in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda it: rank.get(it.nodeid.split("::")[0], len(rank)))
