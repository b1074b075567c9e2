"""The CREX-like hexapod in MuJoCo MJX on soil (thesis §3.3, §8.3): the model, the gait layer,
terrain worlds, rollouts (jit/vmap/sharded, differentiable in soil and gait), the 215 sensor
channels and walk runs to CSV. Uses `soil`.

The modules are the API (`sim.rollout.rollout`, `sim.world.make_world`, …); the names below are
the ones most callers need (the function `rollout` stays `sim.rollout.rollout`: `sim.rollout`
is its module)."""
import contextlib as _contextlib
import io as _io
import sys as _sys

# mujoco-mjx prints "Failed to import warp: …" and "Failed to import mujoco_warp: …" on stdout when
# its optional GPU back end (NVIDIA Warp) is absent, which this package does not use: those two
# lines are dropped, anything else mjx prints goes to stderr, so `--json` output stays clean (the
# first import of mjx happens here)
with _contextlib.redirect_stdout(_io.StringIO()) as _said:
    from mujoco import mjx as _mjx  # noqa: F401
for _line in _said.getvalue().splitlines():
    if _line.strip() and not _line.startswith(("Failed to import warp", "Failed to import mujoco_warp")):
        print(_line, file=_sys.stderr)

from iartec_jax.sim import blocks, crex, gait, rollout, runs, sensors, world  # noqa: E402
from iartec_jax.sim.gait import GaitParams, gait_params  # noqa: E402
from iartec_jax.sim.rollout import (WALK_XLA_OPTIONS, MjxBlocks, Sim, SimParams, SimState, WalkLog,  # noqa: E402
                                    jit_walk, make_sim, metrics, mjx_blocks, rollout_batch, sim_params, walk_program,
                                    walker)
from iartec_jax.sim.sensors import channel_names  # noqa: E402
from iartec_jax.sim.world import TERRAINS, World, WorldError, load_world, make_world, uniform_world  # noqa: E402

__all__ = [n for n in dir() if not n.startswith("_")]
