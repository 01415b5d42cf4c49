"""The one parameter set of an exploration, with the one set of defaults.

The service (`POST /sessions`, `PATCH .../parameters`), the viewer's sliders and the batch
pipeline (`voxplore explore`, `reproduce`) all read `ExplorationParameters`; nothing else holds a
default. Ranges are the body's and the controllers' own, so a value the service accepts is one the
loop can run (`exploration.builder.check_parameters` builds every part to make sure).

    parameters = ExplorationParameters(eps_c=5.0)
    parameters.model_copy(update={"noise": 0.05})     # a changed copy (validate it again)

The TiPI learning rates are sized for 200 slow (2 s) steps; `docs/reproduce.md` says why they
differ from the lpzrobots defaults (eps_c 0.1, eps_a 0.05), and how eps_c = 5 was chosen on
seeds 1–20 from the neutral start.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

Steps = Annotated[int, Field(ge=1, le=1_000_000, description="control steps to run")]
ControlInterval = Annotated[
    float, Field(ge=0.01, le=10.0, description="body time per control step (s)")
]
Amplitude = Annotated[
    float, Field(ge=0.0, lt=1.0, description="cell rest-size change at |motor| = 1 (fraction)")
]
Reduction = Annotated[
    Literal["mean", "last"], Field(description="sensor vector of a step: mean or last sample")
]
Jitter = Annotated[
    float, Field(ge=0.0, le=0.01, description="s.d. of the seeded voxel displacement at reset (m)")
]
NoiseStrength = Annotated[float, Field(ge=0.0, le=10.0, description="sensor noise strength")]
NoiseTau = Annotated[float, Field(gt=0.0, le=1.0, description="noise colour (1 = white)")]
Rate = Annotated[float, Field(ge=0.0, le=100.0, description="learning rate")]
Factor = Annotated[float, Field(ge=0.0, le=100.0)]
TipiWindow = Annotated[int, Field(ge=2, le=19, description="TiPI time window (steps)")]
UnitInterval = Annotated[float, Field(ge=0.0, le=1.0)]
Period = Annotated[float, Field(ge=2.0, le=10_000.0, description="steps per sine cycle")]
PhaseLag = Annotated[float, Field(ge=-1.0, le=1.0, description="lag between motors (cycles)")]
HoldSteps = Annotated[int, Field(ge=1, le=10_000, description="steps each random command holds")]
# At least 1e-6, so that the scaled sensors stay finite (a subnormal scale makes them infinite).
Scale = Annotated[
    float, Field(ge=1e-6, le=1000.0, description="sensor scale seen as 1 by the controller")
]
Start = Annotated[
    Literal["neutral", "seeded_wave"],
    Field(description="initial C: TiPI's own wiring (neutral) or the seeded-wave control"),
]
SensorScalingRule = Annotated[
    Literal["calibrated", "fixed"],
    Field(description="sensor scales: unit rms over a calibration phase, or the fixed scales"),
]
CalibrationSteps = Annotated[
    int, Field(ge=1, le=1000, description="random-command steps of the calibration phase")
]
Coupling = Annotated[
    float,
    Field(ge=-10.0, le=10.0, description="initial TiPI gain, used when the controller starts"),
]


class ExplorationParameters(BaseModel):
    """Every parameter of an exploration, with its default.

    Attributes:
        steps: control steps to run.
        control_interval_s: body time per control step (s).
        actuation_amplitude: cell rest-size change at |motor| = 1.
        sensor_reduction: how a step's sensor samples become its sensor vector.
        initial_jitter_m: s.d. of the seeded voxel displacement at reset (m).
        noise: strength of the coloured uniform noise on the scaled sensors.
        noise_tau: colour of that noise (1 = white).
        eps_c: TiPI controller learning rate (effective step eps_c / 100 at tau = 2).
        eps_a: TiPI forward-model learning rate.
        sense: TiPI factor on the anti-Hebbian term (1 = the exact gradient).
        damping: TiPI cubic pull of C to 1.2·I (TiPI's own default, tipi.md §4).
        tipi_tau: TiPI time window (steps).
        sine_amplitude, sine_period_steps, sine_phase_lag: the sine baseline.
        babbling_amplitude, babbling_hold_steps: the random-babbling baseline.
        sensor_scaling: "calibrated" (the default): before the run, the body makes
            `calibration_steps` steps of uniform random commands in [−1, 1] and each sensor
            channel is then divided by its rms deviation from rest over them, so every channel
            reads O(1) by one rule, the same on the simulator and the rig; "fixed": the two
            scales below (a control for comparisons with earlier runs).
        calibration_steps: length of that calibration phase (control steps).
        acceleration_scale_g: with fixed scaling, what 1 unit of controller input is in g.
        strain_scale: with fixed scaling, what 1 unit of controller input is in strain.
        start: the initial C of TiPI. "neutral" (the default) is TiPI's own default wiring,
            `initial_feedback` times the identity: sensor i drives motor i (both bodies list
            the accelerometer's x, y, z first, then one strain per cell). "seeded_wave" is a
            hand-made control: each cell's own strain to its motor with `initial_feedback`
            plus an antisymmetric ring with `initial_rotation`, itself a travelling-wave
            oscillator (a gait put in by hand, never the default; see
            `exploration.loop.initial_controller_matrix`).
        initial_feedback: gain of the initial C's diagonal.
        initial_rotation: ring gain of the seeded-wave start (unused by the neutral start).
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    steps: Steps = 200
    control_interval_s: ControlInterval = 2.0
    actuation_amplitude: Amplitude = 0.2
    sensor_reduction: Reduction = "mean"
    initial_jitter_m: Jitter = 0.0
    noise: NoiseStrength = 0.1
    noise_tau: NoiseTau = 0.1
    eps_c: Rate = 5.0
    eps_a: Rate = 0.2
    sense: Factor = 1.0
    damping: Factor = 1e-5
    tipi_tau: TipiWindow = 2
    sine_amplitude: UnitInterval = 1.0
    sine_period_steps: Period = 8.0
    sine_phase_lag: PhaseLag = 0.25
    babbling_amplitude: UnitInterval = 1.0
    babbling_hold_steps: HoldSteps = 1
    sensor_scaling: SensorScalingRule = "calibrated"
    calibration_steps: CalibrationSteps = 10
    acceleration_scale_g: Scale = 0.05
    strain_scale: Scale = 0.15
    start: Start = "neutral"
    initial_feedback: Coupling = 1.0
    initial_rotation: Coupling = 1.0


PRE_NEUTRAL_START: dict[str, str] = {"start": "seeded_wave", "sensor_scaling": "fixed"}
"""What runs and sessions recorded before the neutral default (voxplore 2026-12-16) ran under:
their recorded parameters have no `start` key."""


def as_recorded(values: dict[str, Any]) -> dict[str, Any]:
    """Recorded parameters completed with the start they ran: ones without a `start` predate
    the neutral default and ran the seeded wave with fixed scales (`PRE_NEUTRAL_START`), which
    today's defaults would misstate (and a resumed session would not replay)."""
    return values if "start" in values else PRE_NEUTRAL_START | values


START_ONLY: tuple[str, ...] = (
    "initial_jitter_m",
    "sensor_scaling",
    "calibration_steps",
    "start",
    "initial_feedback",
    "initial_rotation",
)
"""Parameters used only when a run starts (reset, initial C): they cannot change while it runs."""

BODY_FIELDS: tuple[str, ...] = ("control_interval_s", "actuation_amplitude", "sensor_reduction")
"""The parameters a body follows while it runs (recorded with every step, replayed on resume)."""

LIVE_FIELDS: tuple[str, ...] = tuple(
    name for name in ExplorationParameters.model_fields if name not in START_ONLY
)
"""The parameters that may change while an exploration runs, from its next step on."""


def describe_start(parameters: Mapping[str, Any], detailed: bool = True) -> str:
    """Which start a run's parameters give, in words: the initial C, the sensor scaling, and
    whether learning is off. `detailed` says how (the report); the short form is the viewer's.
    The one wording of a start, so a control is labelled a control wherever it is shown."""
    start_kind, scaling_kind = parameters.get("start"), parameters.get("sensor_scaling")
    if start_kind == "seeded_wave":
        start = (
            "seeded wave (a control: a hand-made ring oscillator in C₀, ring gain "
            f"{parameters.get('initial_rotation')})"
            if detailed
            else "seeded wave (control)"
        )
    elif start_kind == "neutral":
        start = (
            "neutral (C₀ = I, TiPI's own wiring: sensor i drives motor i)"
            if detailed
            else "neutral (C₀ = I)"
        )
    else:
        start = "not recorded"
    if scaling_kind == "calibrated":
        scaling = "sensors calibrated"
        if detailed:
            steps = parameters.get("calibration_steps")
            scaling += f" (unit rms over {steps} random-command steps)"
    elif scaling_kind == "fixed":
        scaling = "fixed sensor scales"
        if detailed:
            scaling += (
                f" ({parameters.get('acceleration_scale_g')} g and "
                f"{parameters.get('strain_scale')} strain per controller unit)"
            )
    else:
        scaling = "sensor scaling not recorded"
    learning_off = parameters.get("eps_c") == 0 and parameters.get("eps_a") == 0
    return f"{start}, {scaling}" + (", learning off (control)" if learning_off else "")
