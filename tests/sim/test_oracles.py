"""The engine against analytic truth: specs/physics.md §3 (beam theory, vibration, contact)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim.advance import advance
from sim.control import hold, step_to, travelling_wave
from sim.description import (
    FIX_ALL,
    BoundaryCondition,
    Environment,
    Material,
    RobotDescription,
)
from sim.model import STANDARD_GRAVITY_M_S2, build_model
from sim.state import initial_state, kinetic_energy
from tests.sim.reference import elastic_energy

NO_GRAVITY = Environment(gravity_g=0.0, floor_enabled=False)
E, RHO = 1e6, 1000.0


def cantilever(shape, tip_force_n, voxel_size_m=0.01, bond_zeta=1.0, global_zeta=0.0):
    """A block fixed at its x = 0 layer and loaded along −z on its last layer (no gravity)."""
    grid = np.ones(shape, dtype=np.int64)
    root = np.zeros(shape, dtype=bool)
    root[0] = True
    tip = np.zeros(shape, dtype=bool)
    tip[-1] = True
    material = Material(
        youngs_modulus_pa=E,
        density_kg_m3=RHO,
        bond_damping_ratio=bond_zeta,
        global_damping_ratio=global_zeta,
    )
    return RobotDescription(
        "cantilever",
        voxel_size_m,
        (material,),
        grid,
        boundary_conditions=(
            BoundaryCondition(root, fixed_dof=FIX_ALL),
            BoundaryCondition(tip, force_n=(0.0, 0.0, -tip_force_n)),
        ),
        environment=NO_GRAVITY,
    )


def first_mode_global_zeta(shape, a):
    """Global damping ratio that critically damps the block's first bending mode (§1.7)."""
    length = (shape[0] - 0.5) * a
    width, height = shape[1] * a, shape[2] * a
    inertia = width * height**3 / 12
    omega = 1.8751**2 * math.sqrt(E * inertia / (RHO * width * height * length**4))
    return omega / math.sqrt(E * a / (RHO * a**3))


def settle(model, state, measure, chunk_s, max_chunks, tolerance=1e-7):
    """Advance until `measure(state)` changes by less than `tolerance` (relative) per chunk."""
    previous = measure(state)
    for _ in range(max_chunks):
        advance(model, state, hold(model.cell_count), chunk_s)
        value = measure(state)
        if abs(value - previous) <= tolerance * abs(value):
            return value
        previous = value
    raise AssertionError(f"no equilibrium after {max_chunks} chunks: {previous} -> {value}")


def tip_deflection(model):
    tip = model.voxel_grid_index[:, 0] == model.voxel_grid_index[:, 0].max()
    return lambda state: (
        -float(np.mean(state.voxel_position[tip, 2] - model.voxel_initial_position[tip, 2]))
    )


@pytest.mark.parametrize(
    ("voxels", "a", "force"), [(3, 0.001, 5e-6), (11, 0.01, 1e-4), (21, 0.01, 1e-4)]
)
def test_voxel_line_is_an_euler_bernoulli_cantilever(voxels, a, force):
    shape = (voxels, 1, 1)
    description = cantilever(shape, force, a, global_zeta=first_mode_global_zeta(shape, a))
    model = build_model(description)
    length = (voxels - 1) * a
    expected = force * length**3 / (3 * E * a**4 / 12)
    got = settle(model, initial_state(model), tip_deflection(model), 0.05, 400)
    assert got == pytest.approx(expected, rel=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("shape", [(11, 3, 3), (21, 5, 5)])
def test_voxel_block_is_a_timoshenko_cantilever(shape):
    a, force = 0.01, 0.01
    description = cantilever(shape, force, a, global_zeta=first_mode_global_zeta(shape, a))
    model = build_model(description)
    length = (shape[0] - 1) * a
    width, height = shape[1] * a, shape[2] * a
    bending = force * length**3 / (3 * E * width * height**3 / 12)
    shear = force * length / (5 / 6 * E / 2 * width * height)
    got = settle(model, initial_state(model), tip_deflection(model), 0.05, 400)
    assert got == pytest.approx(bending + shear, rel=0.02)


def test_axial_period_of_a_bond():
    a = 0.001
    root = np.array([True, False]).reshape(2, 1, 1)
    description = RobotDescription(
        "bond",
        a,
        (Material(youngs_modulus_pa=E, density_kg_m3=RHO, bond_damping_ratio=0.0),),
        np.ones((2, 1, 1), dtype=np.int64),
        boundary_conditions=(BoundaryCondition(root, fixed_dof=FIX_ALL),),
        environment=NO_GRAVITY,
    )
    model = build_model(description, dt_fraction=0.1)
    state = initial_state(model)
    state.voxel_position[1, 0] += 1e-3 * a
    mass = RHO * a**3
    period = 2 * math.pi * math.sqrt(mass / (E * a))
    samples = advance(model, state, hold(0), 5.2 * period, sample_interval_s=model.dt_s)
    stretch = 2 * samples.com_position_m[:, 0] - a  # COM = (x₀ + x₁)/2 with x₀ = 0
    assert measured_period(samples.time_s, stretch) == pytest.approx(period, rel=1e-3)


def measured_period(time_s, signal):
    """Mean period from the upward zero crossings of `signal` (linear interpolation)."""
    signal = signal - signal.mean()
    up = np.flatnonzero((signal[:-1] < 0) & (signal[1:] >= 0))
    crossings = time_s[up] - signal[up] * (time_s[up + 1] - time_s[up]) / (
        signal[up + 1] - signal[up]
    )
    assert crossings.size >= 3
    return float(np.mean(np.diff(crossings)))


def test_first_bending_frequency_of_a_voxel_line():
    shape, a = (11, 1, 1), 0.01
    loaded = cantilever(shape, 1e-3, a, global_zeta=first_mode_global_zeta(shape, a))
    model = build_model(loaded)
    state = initial_state(model)
    settle(model, state, tip_deflection(model), 0.05, 400)
    free = build_model(cantilever(shape, 0.0, a, bond_zeta=0.0))
    samples = advance(free, state, hold(0), 1.2, sample_interval_s=2e-4)
    length = (shape[0] - 1) * a + a / 2
    inertia = a**4 / 12
    expected_hz = 1.8751**2 / (2 * math.pi) * math.sqrt(E * inertia / (RHO * a * a * length**4))
    got_hz = 1 / measured_period(samples.time_s, samples.com_position_m[:, 2])
    assert got_hz == pytest.approx(expected_hz, rel=5e-3)


def test_free_rest_size_expansion_is_exact():
    shape = (10, 3, 3)
    description = RobotDescription(
        "swelling",
        0.01,
        (Material(global_damping_ratio=0.05),),
        np.ones(shape, dtype=np.int64),
        cell_grid=np.zeros(shape, dtype=np.int64),
        environment=NO_GRAVITY,
    )
    model = build_model(description)
    state = initial_state(model)
    advance(model, state, step_to(np.ones(1), np.full(1, 1.1), ramp_duration_s=0.05), 0.5)
    ends = model.voxel_grid_index[:, 0]
    first, last = np.flatnonzero(ends == 0)[0], np.flatnonzero(ends == 9)[0]
    stretched = np.linalg.norm(state.voxel_position[last] - state.voxel_position[first])
    assert stretched / (9 * 0.01) - 1 == pytest.approx(0.1, abs=1e-6)


def voxel_on_floor(static_mu=0.0, kinetic_mu=0.0, force=(0.0, 0.0, 0.0)):
    material = Material(
        youngs_modulus_pa=E,
        density_kg_m3=RHO,
        static_friction=static_mu,
        kinetic_friction=kinetic_mu,
        collision_damping_ratio=1.0,
    )
    everything = np.ones((1, 1, 1), dtype=bool)
    return RobotDescription(
        "voxel",
        0.01,
        (material,),
        np.ones((1, 1, 1), dtype=np.int64),
        boundary_conditions=(BoundaryCondition(everything, force_n=force),),
    )


def test_floor_sinkage():
    model = build_model(voxel_on_floor())
    state = initial_state(model)
    sinkage = settle(model, state, lambda s: -float(s.voxel_position[0, 2]), 0.01, 100, 1e-9)
    mass = RHO * 0.01**3
    assert sinkage == pytest.approx(mass * STANDARD_GRAVITY_M_S2 / (2 * E * 0.01), rel=1e-6)


@pytest.mark.parametrize("push", [0.5, 1.5])
def test_coulomb_stick_and_slip(push):
    static_mu, kinetic_mu = 1.0, 0.5
    resting = build_model(voxel_on_floor(static_mu, kinetic_mu))
    state = initial_state(resting)
    settle(resting, state, lambda s: -float(s.voxel_position[0, 2]), 0.01, 100, 1e-9)
    weight = resting.voxel_mass[0] * STANDARD_GRAVITY_M_S2
    pushed = build_model(voxel_on_floor(static_mu, kinetic_mu, (push * static_mu * weight, 0, 0)))
    start = state.voxel_position[0, 0]
    samples = advance(pushed, state, hold(0), 0.1, sample_interval_s=pushed.dt_s)
    travel = samples.com_position_m[:, 0] - start
    if push < static_mu:
        assert np.all(travel == 0.0)
    else:
        expected = (push * static_mu - kinetic_mu) * STANDARD_GRAVITY_M_S2
        fitted = 2 * np.polyfit(samples.time_s - samples.time_s[0] + pushed.dt_s, travel, 2)[0]
        assert fitted == pytest.approx(expected, rel=2e-3)


def free_tumbling_block(bond_zeta, seed=0, dt_fraction=None, jitter_m=2e-4):
    rng = np.random.default_rng(seed)
    material = Material(youngs_modulus_pa=E, density_kg_m3=RHO, bond_damping_ratio=bond_zeta)
    description = RobotDescription(
        "tumbler", 0.01, (material,), np.ones((4, 3, 2), dtype=np.int64), environment=NO_GRAVITY
    )
    model = build_model(description, dt_fraction=dt_fraction)
    state = initial_state(model)
    n = model.voxel_count
    state.voxel_position[:] += rng.normal(0, jitter_m, (n, 3))
    state.voxel_linear_momentum[:] = rng.normal(0, 1e-4, (n, 3))
    state.voxel_angular_momentum[:] = rng.normal(0, 1e-9, (n, 3))
    return model, state


def momenta(model, state):
    linear = state.voxel_linear_momentum.sum(axis=0)
    angular = (
        np.cross(state.voxel_position, state.voxel_linear_momentum) + state.voxel_angular_momentum
    ).sum(axis=0)
    return linear, angular


def test_momentum_is_conserved_without_floor_or_damping():
    model, state = free_tumbling_block(bond_zeta=0.0)
    linear0, angular0 = momenta(model, state)
    advance(model, state, hold(0), 0.2)
    linear, angular = momenta(model, state)
    scale = np.abs(state.voxel_linear_momentum).max()
    np.testing.assert_allclose(linear, linear0, atol=1e-12 * scale * model.voxel_count)
    spin = np.abs(angular0).max()
    np.testing.assert_allclose(angular, angular0, atol=1e-9 * spin)


def total_energy(model, state):
    return kinetic_energy(model, state) + elastic_energy(model, state)


def test_energy_is_conserved_without_damping():
    """Symplectic Euler keeps the energy within O(ω·dt) of its start, without drift.

    At small strain (here ~0.5 %) where the frame element is linear; at finite rotations the
    log-map moments are not an exact gradient (an O(strain) relative drift, as in Voxelyze).
    """
    model, state = free_tumbling_block(bond_zeta=0.0, dt_fraction=0.05, jitter_m=5e-5)
    energy0 = total_energy(model, state)
    energies = []
    for _ in range(10):
        advance(model, state, hold(0), 0.01)
        energies.append(total_energy(model, state))
    assert np.max(np.abs(np.array(energies) / energy0 - 1)) < 0.01


def test_energy_decays_with_damping():
    model, state = free_tumbling_block(bond_zeta=1.0)
    linear, _ = momenta(model, state)
    drift = 0.5 * np.sum(linear**2) / model.total_mass_kg  # the centre of mass keeps moving
    energies = [total_energy(model, state) - drift]
    for _ in range(10):
        advance(model, state, hold(0), 0.005)
        energies.append(total_energy(model, state) - drift)
    assert all(later <= earlier * (1 + 1e-9) for earlier, later in itertools.pairwise(energies))
    assert energies[-1] < 0.5 * energies[0]


def tip_twist_rad(model):
    """The twist of the last layer about +x: 2·atan2(q_x, q_w) of its mean orientation."""
    tip = model.voxel_grid_index[:, 0] == model.voxel_grid_index[:, 0].max()
    return lambda state: float(
        2.0
        * np.arctan2(
            np.mean(state.voxel_orientation[tip, 1]), np.mean(state.voxel_orientation[tip, 0])
        )
    )


@pytest.mark.parametrize(("voxels", "a", "torque_nm"), [(2, 0.001, 1e-9), (6, 0.01, 1e-6)])
def test_twisted_voxel_line_turns_by_torque_length_over_gj(voxels, a, torque_nm):
    """A bar fixed at x = 0 with a moment T about its axis at the free end twists by
    θ = T·L/(G·J): G = E/2 (ν = 0), J = a⁴/6, L = (voxels − 1)·a (specs/physics.md §1.3);
    for one bond of 1 mm at 1 nN·m that is the 1.2·10⁻⁵ rad of §3.1."""
    shape = (voxels, 1, 1)
    root = np.zeros(shape, dtype=bool)
    root[0] = True
    tip = np.zeros(shape, dtype=bool)
    tip[-1] = True
    material = Material(
        youngs_modulus_pa=E, density_kg_m3=RHO, bond_damping_ratio=1.0, global_damping_ratio=0.2
    )
    description = RobotDescription(
        "twisted bar",
        a,
        (material,),
        np.ones(shape, dtype=np.int64),
        boundary_conditions=(
            BoundaryCondition(root, fixed_dof=FIX_ALL),
            BoundaryCondition(tip, moment_nm=(torque_nm, 0.0, 0.0)),
        ),
        environment=NO_GRAVITY,
    )
    model = build_model(description)
    shear_modulus, polar_moment = E / 2.0, a**4 / 6.0
    expected = torque_nm * (voxels - 1) * a / (shear_modulus * polar_moment)
    if voxels == 2:
        assert expected == pytest.approx(1.2e-5)
    chunk_s = 200 * model.dt_s
    got = settle(model, initial_state(model), tip_twist_rad(model), chunk_s, 400, 1e-6)
    assert got == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize(
    ("axis", "tilt_deg"), [(1, 20.0), (1, -35.0), (0, 15.0), (0, -50.0), (1, 90.0)]
)
def test_accelerometer_of_a_tilted_robot_reads_g_sin_tilt_on_the_raised_axis(axis, tilt_deg):
    """A block held still (fixed), turned as a whole: +x raised by θ (a turn of −θ about y) or
    +y raised by θ (a turn of +θ about x). An accelerometer at rest reads the specific force
    +g along world up, so in the body frame: g·sin θ on the raised axis, g·cos θ on z, 0 on
    the third (a positive reading on x: the nose is up)."""
    g = STANDARD_GRAVITY_M_S2
    shape = (3, 2, 1)
    description = RobotDescription(
        "tilted block",
        0.01,
        (Material(youngs_modulus_pa=E, density_kg_m3=RHO),),
        np.ones(shape, dtype=np.int64),
        boundary_conditions=(BoundaryCondition(np.ones(shape, dtype=bool), fixed_dof=FIX_ALL),),
        environment=Environment(gravity_g=1.0, floor_enabled=False),
    )
    model = build_model(description)
    state = initial_state(model)
    theta = math.radians(tilt_deg)
    # The unit quaternion (w, x, y, z) of a turn by φ about the world axis e: (cos φ/2, e·sin φ/2).
    turn = -theta if axis == 0 else theta
    quaternion = np.zeros(4)
    quaternion[0] = math.cos(turn / 2)
    quaternion[2 if axis == 0 else 1] = math.sin(turn / 2)
    state.voxel_orientation[:] = quaternion
    samples = advance(model, state, hold(model.cell_count), 20 * model.dt_s, model.dt_s)
    expected = np.zeros(3)
    expected[axis] = g * math.sin(theta)
    expected[2] = g * math.cos(theta)
    np.testing.assert_allclose(samples.acceleration_m_s2[-1], expected, atol=1e-9 * g)


def free_pair(bond_zeta: float) -> tuple:
    """Two free 1 cm voxels along x, no gravity, no global damping."""
    description = RobotDescription(
        "pair",
        0.01,
        (
            Material(
                youngs_modulus_pa=E,
                density_kg_m3=RHO,
                bond_damping_ratio=bond_zeta,
                global_damping_ratio=0.0,
            ),
        ),
        np.ones((2, 1, 1), dtype=np.int64),
        environment=NO_GRAVITY,
    )
    model = build_model(description, dt_fraction=0.1)
    return model, initial_state(model)


@pytest.mark.parametrize("mode", ["stretch", "twist"])
def test_a_critically_damped_bond_returns_without_overshoot(mode):
    """ζ_bond = 1 damps a free pair's relative mode critically (specs/physics.md §1.7: the
    damping 2ζ√(μ·k) with the reduced mass μ = m/2, or inertia I/2 for the twist). Released
    from rest at x₀, x(t) = x₀(1 + ωt)·e^(−ωt), ω = √(k/μ), k = E·a (axial) or E·a³/12
    (torsion, ν = 0): it never crosses zero (an undamped bond swings to −x₀, ζ = 0.5 to −0.16 x₀)
    and at ωt = 4 it is 5e^(−4) x₀ = 0.092 x₀. The engine decays a little slower (0.125 x₀
    stretched, 0.106 x₀ twisted, as of ζ ≈ 1.1); the bound 0.15 x₀ rules out ζ ≥ 1.3 (0.2 x₀)."""
    model, state = free_pair(bond_zeta=1.0)
    a = model.voxel_size_m
    mass = RHO * a**3
    if mode == "stretch":
        start = 1e-4 * a
        state.voxel_position[1, 0] += start
        omega = math.sqrt(E * a / (mass / 2))

        def relative(s):
            return s.voxel_position[1, 0] - s.voxel_position[0, 0] - a
    else:
        start = 1e-3  # rad, half on each voxel, opposite ways
        for voxel, sign in ((0, -1.0), (1, 1.0)):
            state.voxel_orientation[voxel] = [math.cos(start / 4), sign * math.sin(start / 4), 0, 0]
        omega = math.sqrt((E * a**3 / 12) / (mass * a**2 / 6 / 2))

        def relative(s):
            q = s.voxel_orientation
            return 2 * math.atan2(q[1, 1], q[1, 0]) - 2 * math.atan2(q[0, 1], q[0, 0])

    assert relative(state) == pytest.approx(start, rel=1e-9)
    values = []
    period_s = 4.0 / omega
    steps = 40
    for _ in range(steps):
        advance(model, state, hold(0), period_s / steps)
        values.append(relative(state))
    assert min(values) > -1e-3 * start  # no overshoot
    assert 5 * math.exp(-4) * start < values[-1] < 0.15 * start


@pytest.mark.parametrize("stiff_end", ["root", "tip"])
def test_a_bond_of_two_materials_is_two_springs_in_series(stiff_end):
    """specs/physics.md §1.3: E of a two-material link is 2E₁E₂/(E₁ + E₂). A 1 mm bond of
    1 MPa and 3 MPa, fixed at one end, pulled by 1 mN: it stretches F/(E·a) with E = 1.5 MPa,
    whichever end is the stiff one."""
    a, force = 0.001, 1e-3
    soft = Material(youngs_modulus_pa=1e6, density_kg_m3=RHO, global_damping_ratio=0.2)
    stiff = Material(youngs_modulus_pa=3e6, density_kg_m3=RHO, global_damping_ratio=0.2)
    grid = np.array([2, 1] if stiff_end == "root" else [1, 2]).reshape(2, 1, 1)
    root = np.array([True, False]).reshape(2, 1, 1)
    description = RobotDescription(
        "two-material bond",
        a,
        (soft, stiff),
        grid,
        boundary_conditions=(
            BoundaryCondition(root, fixed_dof=FIX_ALL),
            BoundaryCondition(~root, force_n=(force, 0.0, 0.0)),
        ),
        environment=NO_GRAVITY,
    )
    model = build_model(description)
    series = 2 * 1e6 * 3e6 / (1e6 + 3e6)
    got = settle(
        model,
        initial_state(model),
        lambda s: float(s.voxel_position[1, 0] - s.voxel_position[0, 0] - a),
        200 * model.dt_s,
        400,
        1e-6,
    )
    assert got == pytest.approx(force / (series * a), rel=1e-3)


@pytest.mark.parametrize("swollen", [0, 1])
def test_a_link_rests_at_the_mean_of_its_two_voxels_sizes(swollen):
    """specs/physics.md §1.3: rest length L₀ = ½(s₋ + s₊). Two free voxels, one an active cell
    swollen to 1.2 and one passive (1.0): they settle 1.1·a apart, whichever is swollen."""
    cells = np.full((2, 1, 1), -1, dtype=np.int64)
    cells[swollen] = 0
    description = RobotDescription(
        "half-swollen pair",
        0.01,
        (Material(global_damping_ratio=0.05),),
        np.ones((2, 1, 1), dtype=np.int64),
        cell_grid=cells,
        environment=NO_GRAVITY,
    )
    model = build_model(description)
    state = initial_state(model)
    advance(model, state, step_to(np.ones(1), np.full(1, 1.2), ramp_duration_s=0.05), 0.5)
    gap = np.linalg.norm(state.voxel_position[1] - state.voxel_position[0])
    assert gap / 0.01 == pytest.approx(1.1, abs=1e-6)


def test_the_floor_pushes_but_never_pulls():
    """A contact is a spring-damper that only pushes (specs/physics.md §1.4): a voxel just
    below the floor surface (0.1 µm) leaving it at 1 m/s gets k·δ − c·v < 0 from the
    spring-damper, which the floor clamps to 0. Without gravity or drag its momentum stays
    m·v exactly through the step."""
    material = Material(
        youngs_modulus_pa=E,
        density_kg_m3=RHO,
        collision_damping_ratio=1.0,
        global_damping_ratio=0.0,
    )
    description = RobotDescription(
        "leaving voxel",
        0.01,
        (material,),
        np.ones((1, 1, 1), dtype=np.int64),
        environment=Environment(gravity_g=0.0, floor_enabled=True),
    )
    model = build_model(description)
    state = initial_state(model)
    mass = RHO * 0.01**3
    state.voxel_position[0, 2] -= 1e-7
    state.voxel_linear_momentum[0, 2] = mass * 1.0
    advance(model, state, hold(model.cell_count), model.dt_s)
    assert state.voxel_linear_momentum[0, 2] == mass * 1.0


def test_global_rotational_damping_slows_a_free_spin_exponentially():
    """specs/physics.md §1.7: the global drag on rotation is M = −2ζ√(I·E·a³)·ω, so a free
    voxel's spin decays as e^(−t/T) with T = I / (2ζ√(I·E·a³)); after T it is e^(−1)."""
    zeta, a = 0.005, 0.01
    description = RobotDescription(
        "spinning voxel",
        a,
        (Material(youngs_modulus_pa=E, density_kg_m3=RHO, global_damping_ratio=zeta),),
        np.ones((1, 1, 1), dtype=np.int64),
        environment=NO_GRAVITY,
    )
    model = build_model(description)
    state = initial_state(model)
    inertia = RHO * a**3 * a**2 / 6
    time_constant_s = inertia / (2 * zeta * math.sqrt(inertia * E * a**3))
    state.voxel_angular_momentum[0] = inertia * np.array([0.0, 0.0, 10.0])  # 10 rad/s about z
    advance(model, state, hold(model.cell_count), time_constant_s)
    spin = state.voxel_angular_momentum[0, 2] / inertia
    assert spin == pytest.approx(10.0 * math.exp(-1.0), rel=0.01)


def test_a_travelling_wave_lags_each_cell_by_its_phase_step():
    """sim.control.travelling_wave: cell g's rest size is 1 + A·sin(2πft − g·Δφ). Two unlinked
    voxels in cells 0 and 1, Δφ = π/2, at t = 1/(8f): 1 + A·sin(π/4) and 1 + A·sin(−π/4)."""
    grid = np.array([1, 0, 1]).reshape(3, 1, 1)
    cells = np.array([0, -1, 1]).reshape(3, 1, 1)
    description = RobotDescription(
        "two cells", 0.01, (Material(),), grid, cell_grid=cells, environment=NO_GRAVITY
    )
    model = build_model(description)
    state = initial_state(model)
    amplitude, frequency_hz = 0.1, 1.0
    wave = travelling_wave(2, amplitude, frequency_hz, math.pi / 2)
    advance(model, state, wave, 1 / (8 * frequency_hz))
    expected = 1 + amplitude * np.array([math.sin(math.pi / 4), math.sin(-math.pi / 4)])
    np.testing.assert_allclose(state.voxel_rest_scale, expected, atol=1e-3 * amplitude)


def test_cell_strain_reads_the_cells_own_stretch():
    """Cell strain is the mean over a cell's voxels of the mean (length − a)/a of each voxel's
    links (geometric, sim/kernels/sensors.py). A free bar of 4 voxels, cell 0 (voxels 0, 1)
    swollen to 1.1 and cell 1 (voxels 2, 3) held at 1.0; each link rests at the mean of its two
    ends' sizes."""
    shape = (4, 1, 1)
    cells = np.array([0, 0, 1, 1]).reshape(shape)
    description = RobotDescription(
        "two-cell bar",
        0.01,
        (Material(global_damping_ratio=0.05),),
        np.ones(shape, dtype=np.int64),
        cell_grid=cells,
        environment=NO_GRAVITY,
    )
    model = build_model(description)
    state = initial_state(model)
    control = step_to(np.ones(2), np.array([1.1, 1.0]), ramp_duration_s=0.05)
    samples = advance(model, state, control, 0.5, sample_interval_s=0.25)
    # Links at rest: 0-1 at 1.1 a (strain 0.1), 1-2 at 1.05 a (0.05), 2-3 at a (0).
    # Cell 0: voxel 0 has link 0-1 (0.1), voxel 1 has 0-1 and 1-2 (mean 0.075): mean 0.0875.
    # Cell 1: voxel 2 has 1-2 and 2-3 (mean 0.025), voxel 3 has 2-3 (0): mean 0.0125.
    np.testing.assert_allclose(samples.cell_strain[-1], [0.0875, 0.0125], atol=1e-6)


def test_a_turning_voxel_keeps_a_unit_quaternion_even_from_a_rounded_one():
    """Orientations are renormalised every step: a pose whose quaternion is off unit length by
    1e-6 (as one rounded on its way through storage) is a unit quaternion again after a step of
    a spinning voxel, and stays one over many steps."""
    description = RobotDescription(
        "voxel", 0.01, (Material(global_damping_ratio=0.0),), np.ones((1, 1, 1), dtype=np.int64),
        environment=NO_GRAVITY,
    )  # fmt: skip
    model = build_model(description)
    state = initial_state(model)
    state.voxel_orientation[0] = np.array([1.0, 0.0, 0.0, 0.0]) * (1 + 1e-6)
    state.voxel_angular_momentum[0] = model.voxel_inertia[0] * np.array([300.0, -200.0, 100.0])
    advance(model, state, hold(model.cell_count), model.dt_s)
    assert np.linalg.norm(state.voxel_orientation[0]) == pytest.approx(1.0, abs=1e-15)
    advance(model, state, hold(model.cell_count), 1000 * model.dt_s)
    assert np.linalg.norm(state.voxel_orientation[0]) == pytest.approx(1.0, abs=1e-14)


def test_thermal_actuation_expands_a_voxel_by_cte_times_temperature():
    """VoxCAD's thermal actuation (specs/physics.md §1.3): rest size a·(1 + α·T) with
    T = A·sin(2π(t/P + φ)); a passive voxel of α = 0.01 /°C, A = 5 °C, φ = 0, a quarter period
    in: 1 + 0.01·5 = 1.05; three quarters in: 0.95."""
    description = RobotDescription(
        "warm voxel", 0.01, (Material(cte_per_c=0.01),), np.ones((1, 1, 1), dtype=np.int64),
        environment=NO_GRAVITY,
    )  # fmt: skip
    model = build_model(description)
    state = initial_state(model)
    period_s = 0.2
    heating = hold(model.cell_count)._replace(
        temperature_amplitude_c=5.0, temperature_period_s=period_s
    )
    advance(model, state, heating, period_s / 4)
    assert state.voxel_rest_scale[0] == pytest.approx(1.05, abs=1e-5)
    advance(model, state, heating, period_s / 2)
    assert state.voxel_rest_scale[0] == pytest.approx(0.95, abs=1e-5)
