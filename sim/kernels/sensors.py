"""What the robot's sensors read at one sample: the accelerometer at the centre voxel and the
geometric strain of each actuated cell."""

from __future__ import annotations

from sim.kernels import kernel
from sim.kernels.quaternion import rotate


@kernel
def total_momentum(model, state):
    """Σ voxel linear momentum (kg·m/s) as a 3-tuple."""
    px = py = pz = 0.0
    for i in range(model.voxel_mass.shape[0]):
        px += state.voxel_linear_momentum[i, 0]
        py += state.voxel_linear_momentum[i, 1]
        pz += state.voxel_linear_momentum[i, 2]
    return px, py, pz


@kernel
def record_sample(model, state, row, momentum_before, interval_s, samples):
    """Write sample `row` of the `samples` buffers; return the momentum now (for the next one).

    The accelerometer reads the specific force of the centre of mass averaged over the sample
    interval, (ΔP / Δt) / M + g ẑ, in the frame of the sensor voxel: an ideal box-filtered
    accelerometer, so it reads +1 g up at rest and keeps the dynamics rather than aliasing the
    voxels' vibration. Cell strain is geometric: the mean over the cell's voxels of their links'
    (length − a) / a, so a cell that swells reads positive whatever its rest size is. Broken
    links are left out (a voxel with none left reads nothing).
    """
    time_out, com_out, accel_out, strain_out = samples
    px, py, pz = total_momentum(model, state)
    mass = model.total_mass_kg
    ax = (px - momentum_before[0]) / (interval_s * mass)
    ay = (py - momentum_before[1]) / (interval_s * mass)
    az = (pz - momentum_before[2]) / (interval_s * mass) + model.gravity_m_s2
    s = model.sensor_voxel
    q = state.voxel_orientation
    bx, by, bz = rotate(q[s, 0], -q[s, 1], -q[s, 2], -q[s, 3], ax, ay, az)
    time_out[row] = state.time_s[0]
    accel_out[row, 0] = bx
    accel_out[row, 1] = by
    accel_out[row, 2] = bz

    cx = cy = cz = 0.0
    x = state.voxel_position
    for i in range(model.voxel_mass.shape[0]):
        cx += model.voxel_mass[i] * x[i, 0]
        cy += model.voxel_mass[i] * x[i, 1]
        cz += model.voxel_mass[i] * x[i, 2]
    com_out[row, 0] = cx / mass
    com_out[row, 1] = cy / mass
    com_out[row, 2] = cz / mass

    cells = strain_out.shape[1]
    for c in range(cells):
        strain_out[row, c] = 0.0
    a = model.voxel_size_m
    counts = [0] * cells
    for i in range(model.voxel_mass.shape[0]):
        c = model.voxel_cell[i]
        if c < 0:
            continue
        total = 0.0
        links = 0
        for slot in range(6):
            link = model.voxel_link[i, slot]
            if link < 0 or state.link_broken[link]:
                continue
            n, p = model.link_voxel_neg[link], model.link_voxel_pos[link]
            dx, dy, dz = x[p, 0] - x[n, 0], x[p, 1] - x[n, 1], x[p, 2] - x[n, 2]
            total += ((dx * dx + dy * dy + dz * dz) ** 0.5 - a) / a
            links += 1
        if links:
            strain_out[row, c] += total / links
            counts[c] += 1
    for c in range(cells):
        if counts[c]:
            strain_out[row, c] /= counts[c]
    return px, py, pz
