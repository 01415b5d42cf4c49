"""How a session's record becomes a running exploration: robot, body, controller, parameters.

`apply_parameters` is the single place where a `SessionParameters` reaches the body, the sensor
scaling and the controller; the worker calls it at set-up and before the step that follows a
`PATCH` (or a viewer slider). `check_parameters` builds the same objects without a body, so a
value the body or a controller would refuse is answered with 422 before anything runs.

A `backend: rig` session's body is a `RigBody` on the server's shared driver: of the body
parameters only `control_interval_s` applies to it (its valves inflate, hold or vent: there is no
amplitude), and the body never owns the driver, so closing it vents and leaves the link up.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from controller.baselines import (
    BabblingParams,
    PatternParams,
    PatternPlayer,
    RandomBabbling,
    SineController,
    SineParams,
)
from controller.errors import ControllerError
from controller.noise import ColouredUniformNoise, NoiseParams, NoisyController
from controller.protocol import Controller
from controller.tipi import TipiController, TipiParams
from hardware.body import RigBody
from hardware.driver import RigDriver
from hardware.driver_types import RigConfig
from server.errors import InvalidInput, NotFound, Unavailable
from server.exploration import Body, Exploration, SensorScaling, initial_controller_matrix
from server.schemas import Backend, SessionParameters
from server.settings import Settings
from sim.body import BodyParams, SimBody
from sim.description import RobotDescription
from sim.robots import ROBOT_NAMES, load_robot


def read_robot_file(data: bytes) -> RobotDescription:
    """A robot from the bytes of a VoxCAD .vxa/.vxc file (the importer is loaded lazily)."""
    try:
        from sim.voxcad import load_robot_file
    except ImportError:
        raise Unavailable(
            "this installation cannot read VoxCAD files (sim.voxcad.load_robot_file is "
            "missing); use a built-in robot (GET /robots)"
        ) from None
    try:
        description = load_robot_file(data)
    # RobotFileError and DescriptionError are ValueErrors; a hostile file may raise others.
    except (ValueError, SyntaxError) as error:
        raise InvalidInput(f"cannot read the robot file: {error}", ("body", "file")) from None
    if description.cell_count == 0:
        raise InvalidInput(
            "the robot has no actuated cells for a controller to drive; give it voxplore's "
            "<CellId> layer or a material with CTE ≠ 0",
            ("body", "file"),
        )
    return description


def robot_description(name: str, uploaded: bytes | None) -> RobotDescription:
    """The description of a built-in robot, or of an uploaded one given its file's bytes."""
    if uploaded is not None:
        return read_robot_file(uploaded)
    if name not in ROBOT_NAMES:
        raise NotFound(
            f"unknown robot {name!r}; the built-in robots are {', '.join(ROBOT_NAMES)}, "
            "and uploaded ones are listed by GET /robots"
        )
    return load_robot(name)


def body_params(parameters: SessionParameters, base: BodyParams | None = None) -> BodyParams:
    """The body settings a parameter set asks for (others kept from `base`)."""
    return (base or BodyParams()).replace(
        control_interval_s=parameters.control_interval_s,
        actuation_amplitude=parameters.actuation_amplitude,
        reduction=parameters.sensor_reduction,
    )


def make_body(description: RobotDescription, parameters: SessionParameters) -> SimBody:
    """The simulated body of a session (tests replace this to inject faults)."""
    return SimBody(description, body_params(parameters))


RIG_ROBOT = "inchworm"
"""The robot a `backend: rig` session names: the rig is the pneumatic inchworm."""

RIG_MIN_CONTROL_INTERVAL_S = 0.1
"""The shortest control interval on the rig: a step needs several sensor samples."""


def make_rig_body(driver: RigDriver, parameters: SessionParameters, settings: Settings) -> RigBody:
    """The rig body of a session on the server's driver (which it shares, never owns)."""
    return RigBody(
        driver,
        control_interval_s=parameters.control_interval_s,
        command_margin_s=settings.rig_command_margin_s,
        settle_s=settings.rig_settle_s,
        owns_driver=False,
    )


def rig_channel_tables(config: RigConfig) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """The sensor and motor channel tables a rig body with this configuration has."""
    body = RigBody(RigDriver("(not connected)", config), owns_driver=False)  # opens nothing
    return body.sensor_channels, body.motor_channels


def live_body_params(body: Body) -> dict[str, Any]:
    """The body settings of the step just taken, as a step records them (replayed on resume)."""
    if isinstance(body, RigBody):
        return {"control_interval_s": body.control_interval_s}
    params = asdict(body.params)  # type: ignore[attr-defined]
    return {k: params[k] for k in ("control_interval_s", "actuation_amplitude", "reduction")}


def make_controller(
    kind: str,
    n_sensors: int,
    n_motors: int,
    parameters: SessionParameters,
    seed: int,
    pattern: list[list[float]] | None = None,
) -> Controller:
    """A fresh controller of `kind` ("tipi", "sine", "babbling" or "pattern")."""
    if kind == "tipi":
        initial = initial_controller_matrix(
            n_sensors, n_motors, parameters.initial_feedback, parameters.initial_rotation
        )
        tipi = TipiController(
            n_sensors, n_motors, _tipi_params(TipiParams(), parameters), initial_C=initial
        )
        noise = ColouredUniformNoise(n_sensors, _noise_params(parameters), seed=seed)
        return NoisyController(tipi, noise)
    if kind == "sine":
        return SineController(n_sensors, n_motors, _sine_params(parameters))
    if kind == "babbling":
        return RandomBabbling(n_sensors, n_motors, _babbling_params(parameters), seed=seed)
    if kind == "pattern":
        return PatternPlayer(n_sensors, n_motors, PatternParams(np.array(pattern)))
    raise InvalidInput(f"unknown controller {kind!r}; use tipi, sine or babbling")


def build_exploration(
    kind: str,
    description: RobotDescription,
    parameters: SessionParameters,
    seed: int,
    pattern: list[list[float]] | None = None,
) -> Exploration:
    """A simulated body and a controller wired together, `parameters` applied (not yet reset)."""
    return wire_exploration(make_body(description, parameters), kind, parameters, seed, pattern)


def wire_exploration(
    body: Body,
    kind: str,
    parameters: SessionParameters,
    seed: int,
    pattern: list[list[float]] | None = None,
) -> Exploration:
    """`body` and a new controller of `kind` wired together, with `parameters` applied."""
    controller = make_controller(
        kind, len(body.sensor_channels), len(body.motor_channels), parameters, seed, pattern
    )
    exploration = Exploration(body, controller, _scaling(parameters))
    apply_parameters(exploration, parameters)
    return exploration


def apply_parameters(exploration: Exploration, parameters: SessionParameters) -> None:
    """Make body, scaling and controller follow `parameters` from the next step on."""
    body: Any = exploration.body
    if isinstance(body, RigBody):
        body.control_interval_s = parameters.control_interval_s
    else:
        body.params = body_params(parameters, body.params)
    exploration.scaling = _scaling(parameters)
    controller: Any = exploration.controller
    if isinstance(controller, NoisyController):
        controller.noise.params = _noise_params(parameters)
        controller = controller.controller
    if isinstance(controller, TipiController):
        controller.params = _tipi_params(controller.params, parameters)
    elif isinstance(controller, SineController):
        controller.params = _sine_params(parameters)
    elif isinstance(controller, RandomBabbling):
        controller.params = _babbling_params(parameters)


def check_parameters(parameters: SessionParameters, backend: Backend = "sim") -> None:
    """Raise `InvalidInput` if the body or a controller would refuse `parameters`."""
    if backend == "rig" and parameters.control_interval_s < RIG_MIN_CONTROL_INTERVAL_S:
        raise InvalidInput(
            f"control_interval_s = {parameters.control_interval_s} s is too short for the rig: "
            f"use at least {RIG_MIN_CONTROL_INTERVAL_S} s, so that a step has sensor samples",
            ("body", "parameters", "control_interval_s"),
        )
    try:
        body_params(parameters)
        _tipi_params(TipiParams(), parameters)
        _noise_params(parameters)
        _sine_params(parameters)
        _babbling_params(parameters)
        _scaling(parameters)
    except (ValueError, ControllerError) as error:
        raise InvalidInput(f"invalid parameters: {error}", ("body", "parameters")) from None


def _tipi_params(base: TipiParams, parameters: SessionParameters) -> TipiParams:
    return base.replace(eps_c=parameters.eps_c, eps_a=parameters.eps_a, tau=parameters.tipi_tau)


def _noise_params(parameters: SessionParameters) -> NoiseParams:
    return NoiseParams(strength=parameters.noise, tau=parameters.noise_tau)


def _sine_params(parameters: SessionParameters) -> SineParams:
    return SineParams(
        amplitude=parameters.sine_amplitude,
        period=parameters.sine_period_steps,
        phase_lag=parameters.sine_phase_lag,
    )


def _babbling_params(parameters: SessionParameters) -> BabblingParams:
    return BabblingParams(
        amplitude=parameters.babbling_amplitude, hold_steps=parameters.babbling_hold_steps
    )


def _scaling(parameters: SessionParameters) -> SensorScaling:
    return SensorScaling(
        acceleration_scale_g=parameters.acceleration_scale_g, strain_scale=parameters.strain_scale
    )
