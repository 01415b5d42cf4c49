"""The paper's robots by name: `load_robot("inchworm")`, and `ROBOT_NAMES`."""

from __future__ import annotations

from sim.description import RobotDescription
from sim.errors import DescriptionError
from sim.robots.designs import DESIGNS

ROBOT_NAMES: tuple[str, ...] = tuple(DESIGNS)


def load_robot(name: str) -> RobotDescription:
    """One of the built-in robots ("inchworm", "legged", "non-bio-inspired")."""
    try:
        design = DESIGNS[name]
    except KeyError:
        raise DescriptionError(
            f"unknown robot {name!r}; the built-in robots are {', '.join(ROBOT_NAMES)}"
        ) from None
    return design()
