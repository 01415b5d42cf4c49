"""What a session may ask for: a robot there is, and steps within the limit.

Each check raises `InvalidInput` (422) with what to change.
"""

from __future__ import annotations

from server.catalog import RobotCatalog
from server.errors import InvalidInput
from server.settings import Settings

RIG_ROBOT = "inchworm"
"""The robot a `backend: rig` session names: the rig is the pneumatic inchworm."""


def check_steps(settings: Settings, steps: int) -> None:
    """`InvalidInput` if a session asks for more steps than the server allows."""
    if steps > settings.max_steps:
        raise InvalidInput(
            f"steps = {steps} is above this server's limit of {settings.max_steps} "
            "(VOXPLORE_MAX_STEPS)",
            ("body", "parameters", "steps"),
        )


def known_robot(catalog: RobotCatalog, name: str, backend: str = "sim") -> str:
    """`name` if a session on `backend` can use that robot; `InvalidInput` otherwise."""
    if backend == "rig":
        if name != RIG_ROBOT:
            raise InvalidInput(
                f"the rig is the pneumatic {RIG_ROBOT}; a rig session's robot is "
                f"{RIG_ROBOT!r}, not {name!r}",
                ("body", "robot"),
            )
        return name
    if catalog.has(name):
        return name
    raise InvalidInput(
        f"unknown robot {name!r}; the built-in robots are {', '.join(catalog.names())}; "
        "upload a VoxCAD file with POST /robots to use another",
        ("body", "robot"),
    )
