"""The iARTEC loop (thesis ch. 3, §8.7): navigation grid, remote (camera) and local (feet)
acquisition, the SQLite association store, Λ given or learned, the closed-loop walk, scenarios,
analysis and the HTML report. Uses every other room; only `cli` and `tune` use it."""
from iartec_jax.mission.analysis import alpha_beta_of, fraction_on, map_accuracy, path_length, route_of
from iartec_jax.mission.feet import FeetModel, classify_cells
from iartec_jax.mission.grid import GridError, NavGrid, cell_centres, cell_index, from_plan, nav_grid, to_plan, true_classes
from iartec_jax.mission.local import CellObs, Tracker, cell_metrics, class_share, classify_spans
from iartec_jax.mission.loop import LoopConfig, MissionRunError, RunTrace, run_batch, summarize
from iartec_jax.mission.metric import cell_lambda, embodied_costs, lambda_cost, learned_mtcn
from iartec_jax.mission.models import Models, load_models
from iartec_jax.mission.practice import HISTORY_CHANNELS, PracticeWalk, body_runs, leg_runs, practice_spec, practice_walks
from iartec_jax.mission.remote import (HeadCamera, PatchClasses, RemoteMap, cell_patches, classify_patches, fuse, head_camera,
                                       render, seen_unknown, unknown_share)
from iartec_jax.mission.report import write_report
from iartec_jax.mission.runner import run_mission, run_random, validate
from iartec_jax.mission.scenario import (DEFAULT_MTCN, Mission, MissionError, default_mission, load_mission,
                                         random_mission)
from iartec_jax.mission.store import Store, StoreError, open_store

__all__ = [n for n in dir() if not n.startswith("_")]
