"""rollout_batch shards the batch over devices: two host CPU devices give the one-device result."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = r"""
import json, jax, jax.numpy as jnp, numpy as np
from iartec_jax.sim import rollout, sensors, world
assert len(jax.devices()) == 2, jax.devices()
s = rollout.make_sim()
worlds = rollout.stack([world.uniform_world(t)[0] for t in ("tile", "sand", "grass")])
params = rollout.stack([rollout.sim_params(noise=0.0)] * 3)
cmds = jnp.array([[0.1, 0, 0], [0.05, 0.02, 0], [0, 0, 0.2]])
keys = jax.random.split(jax.random.PRNGKey(0), 3)
two = rollout.rollout_batch(s, params, worlds, cmds, keys, 100)[1]
one = rollout.rollout_batch(s, params, worlds, cmds, keys, 100, devices=jax.devices()[:1])[1]
print(json.dumps(dict(
    n_dev=len(jax.devices()), batch=int(two.body_pos.shape[0]),
    # float32 rounding differs between the sharded and the one-device programs; stiff tile contact
    # amplifies it in the forces, so compare channel by channel to 1 % or one noise sigma
    err=float((np.abs(np.asarray(two.channels) - np.asarray(one.channels))
               / (sensors.SIGMAS + 0.01 * np.abs(np.asarray(one.channels)))).max()),
    pos_err=float(np.abs(np.asarray(two.body_pos) - np.asarray(one.body_pos)).max()))))
"""


@pytest.mark.slow
def test_batch_shards_over_two_devices():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, cwd=root, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["n_dev"] == 2 and r["batch"] == 3           # odd batch: padded to 4, padding dropped
    assert r["pos_err"] < 1e-5 and r["err"] < 1.0
