"""Placing the circle task in an arm's workspace when the user gives no centre."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from hydromanip.errors import HydromanipError, TrajectoryError
from hydromanip.model.arm import Arm
from hydromanip.physics.kinematics import evaluate
from hydromanip.physics.measures import ellipsoid_measures
from hydromanip.physics.trajectory import Circle, Task
from hydromanip.studies.sampling import configurations

#: Default radius as a fraction of the arm's reach (the paper: 0.08 m on a 1.02 m arm).
RADIUS_OF_REACH = 0.08


@dataclass(frozen=True)
class Placement:
    """Where the circle was put, and how.

    Attributes:
        circle: The placed circle.
        reach: Largest distance of the end effector from the first joint over the samples [m].
        tried: Number of candidate centres evaluated.
        isotropy: MVE isotropy at the configuration the centre came from.
    """

    circle: Circle
    reach: float
    tried: int
    isotropy: float

    def as_dict(self) -> dict:
        """JSON-serialisable form."""
        return {
            "center_m": list(self.circle.center),
            "radius_m": self.circle.radius,
            "reach_m": self.reach,
            "candidates_tried": self.tried,
            "isotropy_at_center": self.isotropy,
        }


def _reach(arm: Arm, task: Task, samples: int, seed: int):
    """(reach [m], sampled end-effector positions, task Jacobians): the largest distance of the
    end effector from the first joint over seeded configurations (:func:`configurations`)."""
    q = configurations(arm, samples, seed)
    kin = evaluate(arm, q, task.rows)
    base = arm.model.jointPlacements[1].translation  # the first joint's origin
    return float(np.linalg.norm(kin.x - base, axis=1).max()), kin


def default_radius(arm: Arm, task: Task | None = None, samples: int = 512, seed: int = 0) -> float:
    """The radius used when none is given: ``RADIUS_OF_REACH`` times the arm's reach [m]."""
    return RADIUS_OF_REACH * _reach(arm, task or Task(), samples, seed)[0]


def place_circle(
    arm: Arm,
    template: Circle,
    task: Task | None = None,
    radius: float | None = None,
    samples: int = 512,
    candidates: int = 24,
    seed: int = 0,
    feasible=None,
) -> Placement:
    """Find a reachable, feasible centre for a circle shaped like ``template``.

    Seeded configurations inside the joint limits (:func:`configurations`) give end-effector
    positions; those with the best-conditioned Jacobian (highest MVE isotropy) are tried as
    centres, best first, until one whose whole circle can be followed (and, if ``feasible`` is
    given, for which ``feasible(circle)`` is true) is found.

    Args:
        arm: The arm.
        template: Radius, normal, period, laps and rate to keep (its centre is replaced).
        task: Task space (default position).
        radius: Radius [m]; default ``RADIUS_OF_REACH`` times the arm's reach.
        samples: Configurations sampled.
        candidates: Centres tried at most.
        seed: Seed of the configurations.
        feasible: Optional predicate on a candidate circle (e.g. a full run's feasibility).

    Raises:
        TrajectoryError: If no candidate works.
    """
    from hydromanip.physics.trajectory import check_reachable

    task = task or Task()
    reach, kin = _reach(arm, task, samples, seed)
    radius = radius if radius is not None else RADIUS_OF_REACH * reach
    iso = ellipsoid_measures(kin.J * task.weights[:, None]).isotropy
    order = np.argsort(-iso)
    last = None
    for tried, k in enumerate(order[:candidates], start=1):
        circle = replace(template, center=tuple(float(c) for c in kin.x[k]), radius=radius)
        try:
            check_reachable(arm, circle, task.rows)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if feasible is not None and not feasible(circle):
                    continue
        except HydromanipError as exc:
            last = exc
            continue
        return Placement(circle=circle, reach=reach, tried=tried, isotropy=float(iso[k]))
    raise TrajectoryError(
        f"no feasible placement found for a circle of radius {radius:.3g} m among {candidates} "
        f"candidate centres{f' (last: {last})' if last else ''}; give a centre or a smaller "
        "radius",
        params=("center", "radius"),
    )
