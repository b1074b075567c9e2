"""The CREX-like hexapod in MuJoCo MJX on soil (thesis §3.3, §8.3)."""
import contextlib as _contextlib
import sys as _sys

# mujoco-mjx prints "Failed to import warp …" on stdout when its optional GPU back end is absent:
# send it to stderr so that `--json` output stays clean (the first import of mjx happens here)
with _contextlib.redirect_stdout(_sys.stderr):
    from mujoco import mjx as _mjx  # noqa: F401
