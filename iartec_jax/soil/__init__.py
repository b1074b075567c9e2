"""Foot–soil contact (thesis ch. 4, §8.1–8.2): Bekker–Wong terramechanics, the penalty foot, PTP
particles (discrete and smooth), lookup tables and fit files, fits to force logs, the virtual
testbed and its reference soil, force logs. Uses no other room.

The modules are the API (`soil.bekker`, `soil.ptp`, `soil.fit`, …); the names below are the ones
most callers need."""
from iartec_jax.soil import bekker, fit, logs, lookup, objects, penalty, ptp, reference, soilfit, soils, testbed, transport
from iartec_jax.soil.bekker import BekkerSoil, bekker_pressure, janosi_shear, wheel_forces
from iartec_jax.soil.logs import LogError, read_log, write_log
from iartec_jax.soil.objects import ObjectError, Shape, get_object
from iartec_jax.soil.penalty import PenaltyState, penalty_step
from iartec_jax.soil.ptp import Grid, PTPParams, PTPState, make_grid, ptp_step
from iartec_jax.soil.transport import surface_height
from iartec_jax.soil.soilfit import FitFileError, Law, SoilFit, read_fit, shipped_fits, write_fit
from iartec_jax.soil.soils import SOILS, SoilError, get_soil
from iartec_jax.soil.testbed import get_profile, run_experiment

__all__ = [n for n in dir() if not n.startswith("_")]
