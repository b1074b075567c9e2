"""Mission-cost problems: a mission world (a user's mission JSON, the default scenario or a random
world) turned into a `MissionProblem`, and the small random worlds the tuning demonstrations train
and evaluate on. The planner is given the true class of each navigation cell (one-hot), or the
distributions a classifier reported. Units: m, s.
"""
from __future__ import annotations

import math

import numpy as np

from iartec_jax.mission import grid as G
from iartec_jax.mission.scenario import Mission, random_mission
from iartec_jax.sim import rollout
from iartec_jax.tune.mission_cost import MissionProblem, Weights

TUNE_TERRAINS = ("tile", "grass", "sand")          # classes of the Λ tuning worlds
TUNE_SIZE = (3.0, 2.5)                             # [m]
RATE = 50.0                                        # log/control rate of the tuned walks [Hz]


def tune_sim(rate: float = RATE, ramp_time: float = 0.5) -> rollout.Sim:
    """The Sim of mission-cost walks (penalty contact, logged and controlled at `rate` [Hz])."""
    return rollout.make_sim(rate=rate, ramp_time=ramp_time)


def problem_of(mission: Mission, sim: rollout.Sim, *, speed: float = 0.15, class_prob=None, detour: float = 1.6,
               weights: Weights = Weights(), goal_tol: float = 0.15) -> MissionProblem:
    """The MissionProblem of a mission world: its navigation grid with the true classes one-hot (or
    `class_prob` (H, W, C)), a walk long enough for `detour` × the straight distance at `speed` [m/s]
    plus the start ramp, a path of steps of half a cell long enough for the same."""
    g = mission.grid
    G.require_inside(g, mission.start[:2], "start")
    G.require_inside(g, mission.goal, "goal")
    C = len(mission.names)
    if class_prob is None:
        cls = G.true_classes(g, mission.world)
        class_prob = np.eye(C, dtype=np.float32)[cls]
    class_prob = np.asarray(class_prob, np.float32)
    if class_prob.shape != (*g.shape, C):
        raise ValueError(f"class_prob must be {(*g.shape, C)}, got {class_prob.shape}")
    dist = float(np.hypot(mission.goal[0] - mission.start[0], mission.goal[1] - mission.start[1]))
    seconds = detour * dist / speed + 2.0 * sim.ramp_time + 1.0
    n_samples = int(math.ceil(seconds * sim.rate))
    n_path = int(math.ceil(2.5 * detour * dist / (0.5 * g.cell)))
    return MissionProblem(sim=sim, world=mission.world, class_prob=class_prob, origin=tuple(g.origin), h=g.cell,
                          start=tuple(float(v) for v in mission.start), goal=tuple(float(v) for v in mission.goal),
                          n_path=n_path, n_samples=n_samples, goal_tol=goal_tol, weights=weights)


def tune_world(seed: int, size=TUNE_SIZE, terrains=TUNE_TERRAINS) -> Mission:
    """A small random world of Voronoi patches of `terrains` (every class present), start and goal
    2 m apart or more: a training or evaluation world of the Λ tuning."""
    return random_mission(seed, size=size, n_patches=5, cell=0.25, terrains=terrains, min_distance=2.0, margin=0.4)
