"""Gradients end to end (thesis §9.2, §7.5): the differentiable mission cost through planner, path,
controller and MJX walk on soil, its relaxations, and what is tuned by gradient — Λ per class, a
gait per terrain class, the soil under a walk. Uses mission and the rooms below it; only `cli` uses it."""
from iartec_jax.tune.mission_cost import (LoopGains, MissionProblem, Temps, TuneParams, Weights, cost_fn,
                                          default_params, mission_cost, plan_path)
from iartec_jax.tune.problems import TUNE_TERRAINS, problem_of, tune_sim, tune_world
from iartec_jax.tune.relax import path_of, sharpen, soft_lookup, soft_path
from iartec_jax.tune.soil_id import IdError, SoilId, WalkRecord, identify, read_walk, replay_of

__all__ = [n for n in dir() if not n.startswith("_")]
