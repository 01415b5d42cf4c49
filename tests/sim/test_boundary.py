"""Boundary conditions against analytic truth: per-axis fixed rotations (a pinned bar turns about
its free axis as a rigid body, α = F·L / I_pivot), prescribed rotations (a clamped root turned by
θ carries the whole bar round), time-varying loads (a free voxel under a force ramp or a sine
force moves as Newton's law integrated in closed form)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.advance import advance, advance_with_poses
from sim.control import hold
from sim.description import (
    FIX_ALL,
    FIX_RX,
    FIX_RY,
    FIX_TRANSLATION,
    BoundaryCondition,
    Environment,
    LoadProfile,
    Material,
    RobotDescription,
)
from sim.errors import DescriptionError
from sim.kernels.loads import profile_factor
from sim.model import build_model
from sim.state import initial_state
from sim.threads import thread_policy, uses_parallel_kernel

NO_GRAVITY = Environment(gravity_g=0.0, floor_enabled=False)
E, RHO, A = 1e6, 1000.0, 0.01


def voxel_line(voxels, conditions, global_zeta=0.0):
    """A line of `voxels` voxels along x (1 cm, E = 1 MPa, ρ = 1000 kg/m³), no gravity, no floor;
    `conditions` maps a voxel's x index to its boundary condition's keyword arguments."""
    shape = (voxels, 1, 1)
    material = Material(
        youngs_modulus_pa=E,
        density_kg_m3=RHO,
        bond_damping_ratio=1.0,
        global_damping_ratio=global_zeta,
    )
    boundary = []
    for index, arguments in conditions.items():
        region = np.zeros(shape, dtype=bool)
        region[index] = True
        boundary.append(BoundaryCondition(region, **arguments))
    return RobotDescription(
        "line",
        A,
        (material,),
        np.ones(shape, dtype=np.int64),
        boundary_conditions=tuple(boundary),
        environment=NO_GRAVITY,
    )


def test_a_pinned_bar_turns_about_its_free_axis_as_a_rigid_body():
    """Voxel 0 of a 5-voxel line has its translations and its x and y rotations fixed, z free; a
    tip force (0, F_y, F_z) turns the bar about z with the rigid-body angular acceleration
    α = F_y·L / I_pivot, I_pivot = Σ (I_voxel + m r²), while about x and y the root holds like a
    clamp: the pin never turns about them, and the tip's z deflection oscillates about the
    Euler–Bernoulli cantilever's F_z·L³/3EI (its time average over the run is that)."""
    voxels, force_y, force_z = 5, 1.2e-5, 1e-6
    length = (voxels - 1) * A
    pin = FIX_TRANSLATION | FIX_RX | FIX_RY
    robot = voxel_line(
        voxels, {0: {"fixed_dof": pin}, voxels - 1: {"force_n": (0.0, force_y, force_z)}}
    )
    model = build_model(robot)
    state = initial_state(model)
    duration = 0.5
    # the same run as advance() (bit-identical), with the poses of every step
    _, poses = advance_with_poses(model, state, hold(0), duration, frame_interval_s=model.dt_s)

    mass = RHO * A**3
    voxel_inertia = mass * A**2 / 6
    pivot_inertia = sum(voxel_inertia + mass * (i * A) ** 2 for i in range(voxels))
    alpha = force_y * length / pivot_inertia
    expected = 0.5 * alpha * duration**2
    tip, root = state.voxel_position[-1], state.voxel_position[0]
    turned = math.atan2(tip[1] - root[1], tip[0] - root[0])
    # Deviations from the rigid body: the elastic tip deflection, at most twice the static one
    # under a suddenly applied load (δ = F L³/3EI), and the moment arm L·cos θ ≥ L(1 − θ²/2).
    bending = E * A**4 / 12
    static_y = force_y * length**3 / (3 * bending)
    tolerance = 2 * static_y / length + expected**3 / 2
    assert abs(turned - expected) <= tolerance, (turned, expected, tolerance)
    assert expected > 100 * tolerance  # a real rotation, far beyond the bending
    # About x and y the pin is a clamp: no turn at all, and the tip bends as a cantilever only.
    _, qx, qy, qz = state.voxel_orientation[0]
    assert qx == 0.0 and qy == 0.0 and abs(qz) > 0.0
    assert state.voxel_angular_momentum[0, 0] == 0.0 and state.voxel_angular_momentum[0, 1] == 0.0
    # The tip's z deflection, suddenly loaded from rest, oscillates about the static cantilever
    # deflection s = F_z L³/3EI (the links are exact Euler–Bernoulli beams for nodal loads; F_z
    # stays perpendicular to the bar as it turns in the x-y plane, whose spin, ω_z² < 1e-6 ω₁²,
    # stiffens nothing measurably). Each bending mode n, from rest, contributes s_n ≥ 0 to s
    # (Σ s_n = s) and a transient s_n e^(−a t)(cos b t + (a/b) sin b t), whose integral over any
    # [0, T] is at most 2 s_n / b in size. So |mean − s| ≤ 2 s / (b₁ T), b₁ the damped frequency
    # of the first mode (the lowest b): ω₁ ≥ ω_D, Dunkerley's bound 1/ω_D² = Σ_i (m x_i³/3EI +
    # I_voxel x_i/EI), and the bond damping of bending is stiffness-proportional (sim/model.py:
    # β = ζ√(I_link/2k_b), I_link = (m/2)a²/6, k_b = E a³/6), so ζ₁ = β ω₁ / 2 with ω₁ ≤ ω_R =
    # √(3EI/(m L³)) (Rayleigh with the tip mass only): b₁ ≥ ω_D √(1 − (β ω_R / 2)²). The
    # trapezoid rule over every step adds about (ω dt)²/12 of each mode's part: < 1e-4 of s for
    # the first, and the higher modes hold little of s.
    static_z = force_z * length**3 / (3 * bending)
    x = np.arange(1, voxels) * A
    omega_dunkerley = np.sum(mass * x**3 / (3 * bending) + voxel_inertia * x / bending) ** -0.5
    omega_rayleigh = math.sqrt(3 * bending / (mass * length**3))
    beta = math.sqrt((mass / 2 * A**2 / 6) / (2 * E * A**3 / 6))  # ζ_bond = 1
    damped = omega_dunkerley * math.sqrt(1 - (beta * omega_rayleigh / 2) ** 2)
    time_s = np.concatenate(([0.0], poses.time_s))
    tip_z = poses.voxel_position_m[:, -1, 2] - poses.voxel_position_m[:, 0, 2]
    tip_z = np.concatenate(([0.0], tip_z))
    mean_z = np.trapezoid(tip_z, time_s) / time_s[-1]
    tolerance_z = static_z * (2 / (damped * time_s[-1]) + (omega_rayleigh * model.dt_s) ** 2 / 12)
    assert tolerance_z < 0.05 * static_z  # sharp: a tip 5 % stiffer or softer fails
    assert abs(mean_z - static_z) <= tolerance_z, (mean_z, static_z, tolerance_z)


def test_fixing_every_rotation_still_clamps():
    """All three rotations fixed (no prescribed turn): the root never moves or turns, and the tip
    force bends the line as an Euler–Bernoulli cantilever (no rigid rotation). A little global
    damping (a drag, no static force) lets it settle within the run; at rest each voxel sits at
    the static deflection y(x) = F x²(3L − x) / 6EI, turned by θ(x) = F x(2L − x) / 2EI (the beam
    links are exact for a point load at their nodes)."""
    voxels, force = 5, 1e-5
    length = (voxels - 1) * A
    robot = voxel_line(
        voxels, {0: {"fixed_dof": FIX_ALL}, voxels - 1: {"force_n": (0, force, 0)}}, 0.05
    )
    model = build_model(robot)
    state = initial_state(model)
    advance(model, state, hold(0), 0.5)
    # The clamp: exactly where and as the root started, at rest.
    np.testing.assert_array_equal(state.voxel_orientation[0], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(state.voxel_position[0], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(state.voxel_linear_momentum[0], 0.0)
    np.testing.assert_array_equal(state.voxel_angular_momentum[0], 0.0)
    bending = E * A**4 / 12
    x = np.arange(voxels) * A
    deflection = force * x**2 * (3 * length - x) / (6 * bending)
    turn = force * x * (2 * length - x) / (2 * bending)
    np.testing.assert_allclose(state.voxel_position[1:, 1], deflection[1:], rtol=1e-6, atol=0.0)
    turned = 2 * np.arcsin(state.voxel_orientation[1:, 3])  # about z: q = (cos θ/2, 0, 0, sin θ/2)
    np.testing.assert_allclose(turned, turn[1:], rtol=1e-6, atol=0.0)
    np.testing.assert_array_equal(state.voxel_orientation[:, 1:3], 0.0)  # no turn about x, y


def test_a_cantilever_whose_root_is_turned_carries_the_bar_round():
    """The root voxel of a 5-voxel line is fixed in all six DOFs and turned by θ about y: the
    stress-free shape is the whole line turned rigidly about the root, so at rest the tip sits at
    root + L·(cos θ, 0, −sin θ) (a turn about +y takes +x to (cos θ, 0, −sin θ)) and every voxel
    is turned by θ as the root is."""
    voxels, theta = 5, 0.3
    length = (voxels - 1) * A
    robot = voxel_line(
        voxels, {0: {"fixed_dof": FIX_ALL, "rotation_rad": (0.0, theta, 0.0)}}, global_zeta=0.05
    )
    model = build_model(robot)
    state = initial_state(model)
    root_orientation = [math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0]
    np.testing.assert_allclose(state.voxel_orientation[0], root_orientation, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(state.voxel_position[:, 0], np.arange(voxels) * A)  # straight
    advance(model, state, hold(0), 1.0)
    # What is left of the motion bounds the tolerance: a residual oscillation of speed v in the
    # first bending mode (ω₁ ≈ 2π·25 Hz for this line, 1.875²√(EI/ρAL⁴) with L = 4.5a) has an
    # amplitude v/ω₁; v < 10 nm/s makes it below 0.1 nm.
    speed = np.abs(state.voxel_linear_momentum).max() / (RHO * A**3)
    assert speed < 1e-8
    tip = state.voxel_position[-1] - state.voxel_position[0]
    expected = length * np.array([math.cos(theta), 0.0, -math.sin(theta)])
    np.testing.assert_allclose(tip, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(state.voxel_orientation[0], root_orientation, rtol=0, atol=1e-15)
    for orientation in state.voxel_orientation:
        np.testing.assert_allclose(np.abs(orientation), root_orientation, rtol=0, atol=1e-7)


def free_voxel(profile, force_n=1e-3):
    """One voxel, no links, no gravity, no floor, no damping, pushed along x by `force_n` scaled
    by `profile`."""
    shape = (1, 1, 1)
    condition = BoundaryCondition(
        np.ones(shape, dtype=bool), force_n=(force_n, 0.0, 0.0), load_profile=profile
    )
    material = Material(youngs_modulus_pa=E, density_kg_m3=RHO)
    return RobotDescription(
        "voxel",
        A,
        (material,),
        np.ones(shape, dtype=np.int64),
        boundary_conditions=(condition,),
        environment=NO_GRAVITY,
    )


def test_a_free_voxel_under_a_force_ramp_moves_as_f0_t3_over_6mt():
    """F(t) = F₀·t/T (profile points (0, 0), (T, 1)) from rest: x = F₀t³/(6mT) for t ≤ T.
    Semi-implicit Euler with the force of each substep's start sums to F₀dt³(N−1)N(N+1)/(6mT)
    after N steps, a relative shortfall of exactly 1/N²: the tolerance."""
    force, ramp = 1e-3, 0.2
    model = build_model(free_voxel(LoadProfile(time_s=(0.0, ramp), factor=(0.0, 1.0)), force))
    assert model.loads_time_varying
    state = initial_state(model)
    advance(model, state, hold(0), 0.15)
    steps = round(state.time / model.dt_s)
    t, mass = state.time, RHO * A**3
    expected = force * t**3 / (6 * mass * ramp)
    assert state.voxel_position[0, 0] == pytest.approx(expected, rel=1.0 / steps**2 + 1e-12)
    # The discrete sum exactly (the shortfall 1/N² of the docstring).
    dt = model.dt_s
    exact = force * dt**3 * (steps - 1) * steps * (steps + 1) / (6 * mass * ramp)
    assert state.voxel_position[0, 0] == pytest.approx(exact, rel=1e-9)
    assert state.voxel_position[0, 1] == state.voxel_position[0, 2] == 0.0
    # Beyond the ramp the force holds at F₀: the momentum grows by F₀ per second.
    before = state.voxel_linear_momentum[0, 0]
    advance(model, state, hold(0), 0.2)  # now from t = 0.15 to 0.35: 0.05 s ramp, then F₀
    ramp_left = ramp - t
    gained = force * (ramp_left * (t + ramp) / (2 * ramp) + (state.time - ramp))
    # A left sum of a rising force falls short by at most dt·(its rise), here F₀·dt.
    assert abs(state.voxel_linear_momentum[0, 0] - before - gained) <= force * model.dt_s


def test_a_free_voxel_under_a_sine_force_moves_as_its_double_integral():
    """F(t) = F₀ sin ωt (no points, sine amplitude 1) from rest: x = F₀/(mω²)·(ωt − sin ωt).
    Error bound of the integrator: the left sum of F for p is off by at most F₀ω·t·dt/2, the
    right sum of p/m for x by at most F₀·t·dt/(2m), together (F₀dt/m)(ωt²/4 + t/2)."""
    force, frequency = 1e-3, 5.0
    profile = LoadProfile(sine_amplitude=1.0, sine_frequency_hz=frequency)
    model = build_model(free_voxel(profile, force))
    state = initial_state(model)
    advance(model, state, hold(0), 0.43)
    t, mass, omega, dt = state.time, RHO * A**3, 2 * math.pi * frequency, model.dt_s
    expected = force / (mass * omega**2) * (omega * t - math.sin(omega * t))
    bound = force * dt / mass * (omega * t**2 / 4 + t / 2)
    assert abs(state.voxel_position[0, 0] - expected) <= bound
    assert bound < 0.01 * expected  # a sharp test
    velocity = state.voxel_linear_momentum[0, 0] / mass
    expected_velocity = force / (mass * omega) * (1 - math.cos(omega * t))
    assert abs(velocity - expected_velocity) <= force * omega * t * dt / (2 * mass) + 1e-12


def test_a_profile_of_factor_one_is_the_constant_load_bit_for_bit():
    """Table (0, 1): factor 1 at all times, so the same substeps as the constant force."""
    runs = []
    for profile in (None, LoadProfile(time_s=(0.0,), factor=(1.0,))):
        robot = voxel_line(3, {0: {"fixed_dof": FIX_ALL}, 2: {"force_n": (1e-4, 2e-4, -1e-4)}})
        condition = robot.boundary_conditions[1]
        conditions = (
            robot.boundary_conditions[0],
            BoundaryCondition(
                condition.region,
                force_n=condition.force_n,
                moment_nm=(1e-7, 0.0, 0.0),
                load_profile=profile,
            ),
        )
        model = build_model(robot.replace(boundary_conditions=conditions))
        state = initial_state(model)
        advance(model, state, hold(0), 0.05)
        runs.append(state)
    for mine, theirs in zip(*runs, strict=True):
        np.testing.assert_array_equal(mine, theirs)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"time_s": (0.0, 1.0), "factor": (1.0,)}, "2 times but 1 factors"),
        ({"time_s": (0.5, 0.5), "factor": (1.0, 2.0)}, "increase strictly"),
        ({"time_s": (-1.0,), "factor": (1.0,)}, "time_s"),
        ({"sine_frequency_hz": float("nan")}, "sine_frequency_hz"),
    ],
)
def test_a_bad_load_profile_is_refused_with_a_reason(arguments, message):
    with pytest.raises(DescriptionError, match=message):
        LoadProfile(**arguments)


def pinned_plate_under_a_ramped_sine():
    """A 6×3×1 plate, its x = 0 column pinned about z, the far column under a ramped sine force
    and moment: every new feature of the boundary conditions at once."""
    shape = (6, 3, 1)
    root = np.zeros(shape, dtype=bool)
    root[0] = True
    tip = np.zeros(shape, dtype=bool)
    tip[-1] = True
    profile = LoadProfile((0.0, 0.02), (0.0, 1.0), 0.5, 40.0, 0.3)
    conditions = (
        BoundaryCondition(root, FIX_TRANSLATION | FIX_RX | FIX_RY, rotation_rad=(0, 0, 0.1)),
        BoundaryCondition(
            tip, force_n=(0, 3e-4, 1e-4), moment_nm=(0, 1e-6, 0), load_profile=profile
        ),
    )
    material = Material(youngs_modulus_pa=E, density_kg_m3=RHO)
    return RobotDescription(
        "plate",
        A,
        (material,),
        np.ones(shape, dtype=np.int64),
        boundary_conditions=conditions,
        environment=NO_GRAVITY,
    )


def test_boundary_features_give_the_same_run_in_chunks_and_in_parallel():
    """Chunked: bit for bit the state of one call (the profile is evaluated at each substep's
    own time). Parallel: the serial run to rounding, as for every robot (test_parallel.py)."""
    model = build_model(pinned_plate_under_a_ramped_sine())
    runs = {}
    for name, arguments in {
        "one": {},
        "chunks": {"chunk": 7},
        "parallel": {"parallel": True},
    }.items():
        state = initial_state(model)
        # The parallel kernel itself, though the plate is below the policy's serial size.
        with thread_policy(serial_below_voxels=0, adaptive=False):
            assert uses_parallel_kernel(model.voxel_count, True)
            advance(model, state, hold(0), 0.04, **arguments)
        runs[name] = state
    for mine, theirs in zip(runs["one"], runs["chunks"], strict=True):
        np.testing.assert_array_equal(mine, theirs)
    moved = np.abs(runs["one"].voxel_position - model.voxel_initial_position).max()
    assert moved > 1e-6
    np.testing.assert_allclose(
        runs["parallel"].voxel_position, runs["one"].voxel_position, rtol=0, atol=1e-9 * moved
    )
    np.testing.assert_allclose(
        runs["parallel"].voxel_orientation, runs["one"].voxel_orientation, rtol=0, atol=1e-9
    )
    # The model itself is never written: its constant loads are what the description gives.
    np.testing.assert_array_equal(model.voxel_external_force, 0.0)


def test_the_profile_kernel_equals_numpys_interpolation_on_random_tables():
    """`profile_factor` against its obvious NumPy form: np.interp (which holds the end values
    beyond the ends) plus the sine, at random times inside, before and after random tables."""
    rng = np.random.default_rng(3)
    profiles = []
    for points in (0, 1, 2, 5, 40):
        times = np.sort(rng.choice(np.linspace(0.0, 2.0, 2001), points, replace=False))
        factors = rng.normal(size=points)
        sine = (rng.normal(), rng.uniform(0.0, 20.0), rng.uniform(-3.0, 3.0)) if points % 2 else ()
        profiles.append(LoadProfile(tuple(times), tuple(factors), *sine))
    shape = (len(profiles), 1, 1)
    conditions = []
    for index, profile in enumerate(profiles):
        region = np.zeros(shape, dtype=bool)
        region[index] = True
        conditions.append(BoundaryCondition(region, force_n=(1.0, 0, 0), load_profile=profile))
    robot = voxel_line(len(profiles), {}).replace(boundary_conditions=tuple(conditions))
    model = build_model(robot)
    for index, profile in enumerate(profiles):
        for t in rng.uniform(-0.5, 2.5, 200):
            table = np.interp(t, profile.time_s, profile.factor) if profile.time_s else 0.0
            angle = 2 * np.pi * profile.sine_frequency_hz * t + profile.sine_phase_rad
            expected = table + profile.sine_amplitude * np.sin(angle)
            assert profile_factor(model, index, t) == pytest.approx(expected, rel=1e-12, abs=1e-14)
