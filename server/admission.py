"""What a session may ask for: a robot there is, steps within the limit, steps of bounded work.

Each check raises `InvalidInput` (422) with what to change. The work of a step: a control step
advances the robot by `control_interval_s` in time steps of the robot's own `VoxelModel.dt_s`,
which its file sets (DtFrac, Lattice_Dim, density, stiffness), so a valid file can ask for 10¹⁰
substeps a step. A simulated session is refused at create, start, resume, replay and at a `PATCH`
of `control_interval_s` when a step would take more substeps, or more voxel-substeps (substeps ×
voxels), than the server's settings allow. The body's settle at reset is one advance too, so it
counts as a step.
"""

from __future__ import annotations

from exploration.builder import body_params
from exploration.parameters import ExplorationParameters
from server.catalog import RobotCatalog
from server.errors import InvalidInput
from server.settings import Settings
from sim.advance import substep_count
from sim.model import VoxelModel

RIG_ROBOT = "inchworm"
"""The robot a `backend: rig` session names: the rig is the pneumatic inchworm."""

CONTROL_INTERVAL = ("body", "parameters", "control_interval_s")
"""Where the step's length lies in a `POST /sessions` body."""


def check_session_work(
    catalog: RobotCatalog,
    settings: Settings,
    robot: str,
    backend: str,
    parameters: ExplorationParameters,
    location: tuple[str | int, ...] = CONTROL_INTERVAL,
) -> None:
    """`check_step_work` for a session on `backend` (the rig paces itself: nothing to check)."""
    if backend == "sim":
        check_step_work(robot, catalog.get(robot).model, parameters, settings, location)


def check_step_work(
    robot: str,
    model: VoxelModel,
    parameters: ExplorationParameters,
    settings: Settings,
    location: tuple[str | int, ...] = CONTROL_INTERVAL,
) -> None:
    """Raise `InvalidInput` if one step (or the settle) of `robot` under `parameters` would take
    more substeps or voxel-substeps than `settings` allow; the message names both figures."""
    settle_s = body_params(parameters).settle_s
    interval_s = parameters.control_interval_s
    duration_s, what = (
        (interval_s, f"control_interval_s {interval_s:g} s")
        if interval_s >= settle_s
        else (settle_s, f"the {settle_s:g} s settle at reset (it is one step too)")
    )
    substeps = substep_count(model, duration_s)
    voxels = model.voxel_count
    work = substeps * voxels
    limit_substeps = settings.max_substeps_per_step
    limit_work = settings.max_voxel_substeps_per_step
    if substeps <= limit_substeps and work <= limit_work:
        return
    longest_s = min(limit_substeps, limit_work // voxels) * model.dt_s
    shorter = (
        f"a control_interval_s of at most {longest_s:.3g} s, or " if longest_s >= settle_s else ""
    )
    raise InvalidInput(
        f"a step of robot {robot!r} is too much work for this server: {what} / the robot's time "
        f"step {model.dt_s:.3g} s = {substeps:,} substeps per step, × {voxels} voxels = "
        f"{work:,} voxel-substeps; the limits are {limit_substeps:,} substeps "
        f"(VOXPLORE_MAX_SUBSTEPS_PER_STEP) and {limit_work:,} voxel-substeps "
        f"(VOXPLORE_MAX_VOXEL_SUBSTEPS_PER_STEP) per step. Use {shorter}a robot with a larger "
        "time step (its file's DtFrac, Lattice_Dim, density and stiffness set it: "
        "dt = DtFrac · a/(2π) · √(ρ/E))",
        location,
    )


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
