"""Planning: trajectories chosen by an objective rather than authored (pure computation).

* minimum-effort trajectories — the thesis' ch. 7 optimal control (spacetime constraints);
* potential-field paths around obstacles — the thesis' ch. 8 (Laplace-relaxed grid potential,
  cost αP + βD, a shortest-path search).

Like the rest of ``controllers`` this package does no I/O and reads no clock; the daemon runs
planners off the control tick and plays their results as motions.
"""

from motiond.controllers.planning.effort import (
    DEFAULT_CORRIDOR,
    DEFAULT_METHOD,
    METHODS,
    EffortPlan,
    min_effort_through_keys,
    plan_min_effort,
)

__all__ = [
    "DEFAULT_CORRIDOR",
    "DEFAULT_METHOD",
    "METHODS",
    "EffortPlan",
    "min_effort_through_keys",
    "plan_min_effort",
]
