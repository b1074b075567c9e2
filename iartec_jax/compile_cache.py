"""A persistent cache of compiled XLA programs for the `iartec` command (JAX's own compilation
cache, `jax.experimental.compilation_cache`), so that a second run of a command does not compile
again what an earlier one compiled.

Most of a short run's time is compilation (an MJX walk compiles for 15–25 s on a 2-core CPU and
then walks a second in ~0.3 s), and every `iartec` call is a fresh process. With the cache, a
program compiled once (the same walker, planner or classifier for arrays of the same shapes and
the same jax/jaxlib and machine) is read back instead of compiled. The cache holds executables,
never results: outputs are the same with or without it.

Where: `$IARTEC_COMPILE_CACHE` if it names a folder; off if it is `0`, `off` or `no`; otherwise
`$XDG_CACHE_HOME/iartec-jax/xla` (default `~/.cache/iartec-jax/xla`). A `JAX_COMPILATION_CACHE_DIR`
already set (JAX reads it itself) is left as it is. The folder is kept below `MAX_BYTES` (least
recently used entries go first); a folder that cannot be made turns the cache off silently.
"""
from __future__ import annotations

import os
from pathlib import Path

#: the cache's size bound [bytes] (JAX evicts the least recently used entries beyond it)
MAX_BYTES = 2 * 1024**3
#: programs that compile faster than this [s] are not worth a file
MIN_COMPILE_S = 1.0
OFF = ("0", "off", "no", "false")


def cache_dir(environ=None) -> Path | None:
    """The folder the `iartec` command caches compiled programs in (None: off; see the module
    docstring), from `environ` (default os.environ). Does not create it."""
    env = os.environ if environ is None else environ
    if env.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(env["JAX_COMPILATION_CACHE_DIR"])
    v = env.get("IARTEC_COMPILE_CACHE", "").strip()
    if v.lower() in OFF:
        return None
    if v:
        return Path(v).expanduser()
    base = env.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "iartec-jax" / "xla"


def enable(environ=None) -> Path | None:
    """Turn JAX's persistent compilation cache on for this process at `cache_dir(environ)`;
    returns the folder, or None when off or when the folder cannot be made. Call before the first
    compilation. A `JAX_COMPILATION_CACHE_DIR` in the environment is JAX's own setting and is left
    to it (with its own size and time thresholds)."""
    import jax

    env = os.environ if environ is None else environ
    d = cache_dir(env)
    if d is None or env.get("JAX_COMPILATION_CACHE_DIR"):    # off, or JAX's own setting (JAX applies it)
        return d
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    if not os.access(d, os.W_OK):
        return None
    jax.config.update("jax_compilation_cache_dir", str(d))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    return d
