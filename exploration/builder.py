"""The one builder: robot + parameters + controller kind + seed → an `Exploration`.

    exploration = simulated_exploration(load_robot("inchworm"), "tipi", parameters, seed=1)
    exploration = build_exploration(rig_body(driver, parameters), "tipi", parameters, seed=1)
    exploration.apply(parameters)   # a PATCH or a slider: body, scaling and controller follow

Each factory returns what it built together with its *updater*, the one function that makes that
part follow a new `ExplorationParameters`, so no caller ever asks which kind of body or controller
it holds. `check_parameters` builds every part's settings without a body, so a value a part
would refuse is refused before anything runs.

A rig body runs on the service's shared driver: of the body parameters only `control_interval_s`
applies to it (its valves inflate, hold or vent: there is no amplitude), and it never owns the
driver, so closing it vents and leaves the link up.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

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
from exploration.body import Body, Channel
from exploration.errors import BadParameters
from exploration.loop import Exploration, SensorScaling, initial_controller_matrix
from exploration.parameters import ExplorationParameters
from hardware.body import RigBody
from hardware.driver import RigDriver
from hardware.driver_types import RigConfig
from sim.body import BodyParams, SimBody
from sim.description import RobotDescription

ControllerKind = Literal["tipi", "sine", "babbling", "pattern"]
"""The controllers an exploration can run (`pattern` plays a recorded cycle open-loop)."""

CONTROLLER_KINDS: tuple[ControllerKind, ...] = ("tipi", "sine", "babbling", "pattern")

Updater = Callable[[ExplorationParameters], None]
"""Makes one built part follow new parameters from its next step on."""

RIG_MIN_CONTROL_INTERVAL_S = 0.1
"""The shortest control interval on the rig: a step needs several sensor samples."""


# --- bodies --------------------------------------------------------------------------------


def body_params(parameters: ExplorationParameters, base: BodyParams | None = None) -> BodyParams:
    """The simulated body's settings for `parameters` (others kept from `base`)."""
    return (base or BodyParams()).replace(
        control_interval_s=parameters.control_interval_s,
        actuation_amplitude=parameters.actuation_amplitude,
        reduction=parameters.sensor_reduction,
        initial_jitter_m=parameters.initial_jitter_m,
    )


def sim_body(
    description: RobotDescription,
    parameters: ExplorationParameters,
    should_stop: Callable[[], bool] | None = None,
) -> tuple[SimBody, Updater]:
    """A simulated body of `description` and its updater; `should_stop` abandons the step in
    flight (`SimulationStopped`) within one chunk of substeps once it answers True."""
    body = SimBody(description, body_params(parameters), should_stop)

    def update(changed: ExplorationParameters) -> None:
        body.params = body_params(changed, body.params)

    return body, update


def rig_body(
    driver: RigDriver,
    parameters: ExplorationParameters,
    command_margin_s: float | None = None,
    settle_s: float | None = None,
) -> tuple[RigBody, Updater]:
    """A rig body on `driver` (which it shares, never owns) and its updater.

    `command_margin_s` and `settle_s` default to `RigBody`'s own.
    """
    timing: dict[str, Any] = {"command_margin_s": command_margin_s, "settle_s": settle_s}
    body = RigBody(
        driver,
        control_interval_s=parameters.control_interval_s,
        owns_driver=False,
        **{name: value for name, value in timing.items() if value is not None},
    )

    def update(changed: ExplorationParameters) -> None:
        body.control_interval_s = changed.control_interval_s

    return body, update


def rig_channel_tables(config: RigConfig) -> tuple[tuple[Channel, ...], tuple[Channel, ...]]:
    """The sensor and motor channel tables a rig body with this configuration has."""
    body = RigBody(RigDriver("(not connected)", config), owns_driver=False)  # opens nothing
    return body.sensor_channels, body.motor_channels


# --- controllers ---------------------------------------------------------------------------


def make_controller(
    kind: ControllerKind,
    n_sensors: int,
    n_motors: int,
    parameters: ExplorationParameters,
    seed: int,
    pattern: list[list[float]] | None = None,
) -> tuple[Controller, Updater]:
    """A fresh controller of `kind` and its updater."""
    if kind == "tipi":
        initial = initial_controller_matrix(
            n_sensors,
            n_motors,
            parameters.initial_feedback,
            parameters.initial_rotation,
            start=parameters.start,
        )
        tipi = TipiController(
            n_sensors, n_motors, tipi_params(TipiParams(), parameters), initial_C=initial
        )
        noisy = NoisyController(
            tipi, ColouredUniformNoise(n_sensors, noise_params(parameters), seed=seed)
        )

        def update_tipi(changed: ExplorationParameters) -> None:
            noisy.noise.params = noise_params(changed)
            tipi.params = tipi_params(tipi.params, changed)

        return noisy, update_tipi
    if kind == "sine":
        sine = SineController(n_sensors, n_motors, sine_params(parameters))
        return sine, lambda changed: setattr(sine, "params", sine_params(changed))
    if kind == "babbling":
        babbling = RandomBabbling(n_sensors, n_motors, babbling_params(parameters), seed=seed)
        return babbling, lambda changed: setattr(babbling, "params", babbling_params(changed))
    if kind == "pattern":
        if pattern is None:
            raise BadParameters("a pattern controller needs the pattern's motor cycle")
        player = PatternPlayer(n_sensors, n_motors, PatternParams(np.array(pattern)))
        return player, lambda changed: None
    raise BadParameters(f"unknown controller {kind!r}; use one of {', '.join(CONTROLLER_KINDS)}")


def tipi_params(base: TipiParams, parameters: ExplorationParameters) -> TipiParams:
    """TiPI's learning parameters for `parameters` (the others kept from `base`)."""
    return base.replace(
        eps_c=parameters.eps_c,
        eps_a=parameters.eps_a,
        sense=parameters.sense,
        damping=parameters.damping,
        tau=parameters.tipi_tau,
    )


def noise_params(parameters: ExplorationParameters) -> NoiseParams:
    """The sensor noise in front of TiPI."""
    return NoiseParams(strength=parameters.noise, tau=parameters.noise_tau)


def sine_params(parameters: ExplorationParameters) -> SineParams:
    """The sine baseline's settings."""
    return SineParams(
        amplitude=parameters.sine_amplitude,
        period=parameters.sine_period_steps,
        phase_lag=parameters.sine_phase_lag,
    )


def babbling_params(parameters: ExplorationParameters) -> BabblingParams:
    """The random-babbling baseline's settings."""
    return BabblingParams(
        amplitude=parameters.babbling_amplitude, hold_steps=parameters.babbling_hold_steps
    )


# --- explorations --------------------------------------------------------------------------


def build_exploration(
    body: tuple[Body, Updater],
    kind: ControllerKind,
    parameters: ExplorationParameters,
    seed: int,
    pattern: list[list[float]] | None = None,
) -> Exploration:
    """A body (with its updater) and a new controller of `kind` wired together (not yet reset)."""
    part, update_body = body
    controller, update_controller = make_controller(
        kind, len(part.sensor_channels), len(part.motor_channels), parameters, seed, pattern
    )
    return Exploration(
        part,
        controller,
        SensorScaling.of(parameters),
        updaters=(update_body, update_controller),
        parameters=parameters,
    )


def simulated_exploration(
    description: RobotDescription,
    kind: ControllerKind,
    parameters: ExplorationParameters,
    seed: int,
    pattern: list[list[float]] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> Exploration:
    """A simulated body of `description` and a controller of `kind`, wired (not yet reset);
    `should_stop` as in `sim_body`."""
    body = sim_body(description, parameters, should_stop)
    return build_exploration(body, kind, parameters, seed, pattern)


def check_parameters(parameters: ExplorationParameters, on_rig: bool = False) -> None:
    """Raise `BadParameters` if the body or a controller would refuse `parameters`."""
    if on_rig and parameters.control_interval_s < RIG_MIN_CONTROL_INTERVAL_S:
        raise BadParameters(
            f"control_interval_s = {parameters.control_interval_s} s is too short for the rig: "
            f"use at least {RIG_MIN_CONTROL_INTERVAL_S} s, so that a step has sensor samples",
            "control_interval_s",
        )
    try:
        body_params(parameters)
        tipi_params(TipiParams(), parameters)
        noise_params(parameters)
        sine_params(parameters)
        babbling_params(parameters)
        SensorScaling.of(parameters)
    except (ValueError, ControllerError) as error:
        raise BadParameters(f"invalid parameters: {error}") from None
