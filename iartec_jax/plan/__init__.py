"""Terrain-aware planning and path following (thesis chapter 7): the E*-style navigation function
(first and second order, differentiable in the costs, replanning), path extraction, the metric of
terrain classes (MTCN), the α–β rule and the path-following controllers. Uses no other room."""
from iartec_jax.plan import alpha_beta, analytic, eikonal, follow, layout, mtcn, navfn, path, second_order
from iartec_jax.plan.eikonal import PlanError, validate_cost
from iartec_jax.plan.follow import Gains, Path, make_path
from iartec_jax.plan.mtcn import MTCNError, lambda_map
from iartec_jax.plan.navfn import check_goal, navigation, replan
from iartec_jax.plan.path import descend, extract

__all__ = [n for n in dir() if not n.startswith("_")]
