"""The `iartec` command's persistent compilation cache: where it lives (environment rules), off
when asked or when the folder cannot be made, JAX's own setting left alone; and a second process
reads a program back instead of compiling it, with the same result."""
import json
import os
import subprocess
import sys
from pathlib import Path

import jax

from iartec_jax import compile_cache as cc


def test_where_the_cache_lives(tmp_path):
    assert cc.cache_dir({}) == Path(os.path.expanduser("~")) / ".cache" / "iartec-jax" / "xla"
    assert cc.cache_dir({"XDG_CACHE_HOME": "/c"}) == Path("/c/iartec-jax/xla")
    assert cc.cache_dir({"IARTEC_COMPILE_CACHE": str(tmp_path / "x"), "XDG_CACHE_HOME": "/c"}) == tmp_path / "x"
    for off in ("0", "off", "No", "FALSE"):
        assert cc.cache_dir({"IARTEC_COMPILE_CACHE": off}) is None
    # JAX's own variable wins over ours and is left to JAX
    assert cc.cache_dir({"JAX_COMPILATION_CACHE_DIR": "/j", "IARTEC_COMPILE_CACHE": "0"}) == Path("/j")


def test_enable_sets_jax_config_or_stays_off(tmp_path):
    keys = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs", "jax_compilation_cache_max_size")
    before = {k: getattr(jax.config, k) for k in keys}
    try:
        assert cc.enable({"IARTEC_COMPILE_CACHE": "off"}) is None
        assert jax.config.jax_compilation_cache_dir == before["jax_compilation_cache_dir"]
        blocker = tmp_path / "file"
        blocker.write_text("")
        assert cc.enable({"IARTEC_COMPILE_CACHE": str(blocker / "sub")}) is None      # cannot be made: off
        assert jax.config.jax_compilation_cache_dir == before["jax_compilation_cache_dir"]
        assert cc.enable({"JAX_COMPILATION_CACHE_DIR": "/elsewhere"}) == Path("/elsewhere")
        assert jax.config.jax_compilation_cache_dir == before["jax_compilation_cache_dir"]   # JAX's to apply
        d = cc.enable({"IARTEC_COMPILE_CACHE": str(tmp_path / "xla")})
        assert d == tmp_path / "xla" and d.is_dir()
        assert jax.config.jax_compilation_cache_dir == str(d)
        assert jax.config.jax_compilation_cache_max_size == cc.MAX_BYTES
    finally:
        for k, v in before.items():
            jax.config.update(k, v)


PROBE = """
import json, sys, time
import jax, jax.numpy as jnp
from iartec_jax import compile_cache
compile_cache.MIN_COMPILE_S = 0.0
compile_cache.enable()
hits = []
jax.monitoring.register_event_listener(lambda e, **kw: hits.append(e) if e.endswith("cache_hits") else None)
f = jax.jit(lambda x: jnp.cumsum(jnp.sin(x) * jnp.arange(4096.0)) @ jnp.cos(x))
v = float(f(jnp.linspace(0.0, 1.0, 4096)))
print(json.dumps(dict(value=v, hits=len(hits))))
"""


def test_a_second_process_reads_the_program_back(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env.update(IARTEC_COMPILE_CACHE=str(tmp_path / "xla"), JAX_PLATFORMS="cpu")
    runs = [json.loads(subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True,
                                      check=True).stdout.strip().splitlines()[-1]) for _ in range(2)]
    assert runs[0]["hits"] == 0 and runs[1]["hits"] >= 1, runs
    assert runs[0]["value"] == runs[1]["value"]                 # executables cached, never results
    assert any((tmp_path / "xla").iterdir())


def test_the_command_reads_programs_back_with_a_clean_stderr(tmp_path):
    """A process set up as the `iartec` command (cli/main.py loaded before jax, the sim room
    imported) reads a program back without XLA's per-program C++ log lines on stderr (on CPUs whose
    XLA target carries tuning features they were ERROR lines: "Target machine feature
    +prefer-no-gather is not supported …") and without mujoco-mjx's "Failed to import warp"."""
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", "TF_CPP_MIN_LOG_LEVEL")}
    env.update(IARTEC_COMPILE_CACHE=str(tmp_path / "xla"), JAX_PLATFORMS="cpu")
    probe = "import iartec_jax.cli.main\nimport iartec_jax.sim\n" + PROBE
    runs = [subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
            for _ in range(2)]
    assert json.loads(runs[1].stdout.strip().splitlines()[-1])["hits"] >= 1
    for r in runs:
        assert not any(w in r.stderr for w in ("cpu_aot_loader", "pjrt_executable", "Failed to import")), r.stderr[-2000:]
