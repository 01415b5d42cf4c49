"""The paper's robots by name: `load_robot("inchworm")`, and `ROBOT_NAMES`.

Each robot is a VoxCAD file in this package (`inchworm.vxa`, `legged.vxa`,
`non-bio-inspired.vxa`: open and edit them in VoxCAD), written from the designs in
`sim.robots.designs`, whose docstrings are the robots' spec sheets.
"""

from __future__ import annotations

from importlib import resources

from sim.description import RobotDescription
from sim.errors import DescriptionError
from sim.robots.designs import DESIGNS

ROBOT_NAMES: tuple[str, ...] = tuple(DESIGNS)


def robot_file(name: str) -> str:
    """The packaged VoxCAD text of a built-in robot."""
    if name not in DESIGNS:
        raise DescriptionError(
            f"unknown robot {name!r}; the built-in robots are {', '.join(ROBOT_NAMES)}"
        )
    return resources.files(__package__).joinpath(f"{name}.vxa").read_text(encoding="iso-8859-1")


def load_robot(name: str) -> RobotDescription:
    """One of the built-in robots ("inchworm", "legged", "non-bio-inspired"), from its file."""
    from sim.voxcad import loads_vxa

    return loads_vxa(robot_file(name), name=name)
