"""The material stage: the links' axial stress from their constitutive model (specs/physics.md
§1.3, §1.10, §1.11), a pass after `evaluate_links`, run only where the model enables it
(`VoxelModel.material_stage_enabled`), so a robot of linear materials without volume effects
never pays for it.

`evaluate_links` gives every link the axial force E·A·ε. The link frame's x axis is exactly the
chord r/|r|, so replacing that force by σ·A_t changes the force on the two ends by ±Δ·r/|r| and
leaves the moments balanced as they were (M_pos = r × F − M_neg gains r × Δr/|r| = 0): linear and
angular momentum stay conserved. The stress σ:

* Poisson's ratio ("volume effects"): σ = Ê((1−ν)ε + ν·Σε_t) with Ê = E/((1+ν)(1−2ν)), Σε_t the
  mean of the two end voxels' transverse strain sums (their strains along the two axes other than
  the link's), on the transverse area A_t, the mean of a²(1+ε_t1)(1+ε_t2) at the two ends. A
  voxel's strain along an axis is the mean of its links' strains on that axis (the single one on
  a free face); an axis that is not "in tension" (linked on both sides, or on one side with the
  voxel fixed or forced along that axis) gets (1 + Σε_tension)^(−ν) − 1 (`voxel_strains`). The
  voxel strains are those of the current substep's links (one extra pass over the voxels).
* A stress–strain curve (bilinear or data): the axial stress follows the curve in tension beyond
  its first segment; compression and the first segment follow E. Bending and torsion stay on the
  elastic modulus, as in Voxelyze. With ν as well, σ = Ê((1−ν)σ_curve/E + ν·Σε_t) (voxplore's
  choice; exact for the linear case).
* Yield: once a link has been beyond its largest strain so far, it unloads along E from there:
  σ = E(ε − offset) with offset = ε_max − σ(ε_max)/E (kept in the state, per link).
* Failure: a link whose stress or strain exceeds its material's limit breaks for good: all its
  loads are zero from then on (`VoxelState.link_broken`).

The bond damping of the axial motion stays the one `evaluate_links` computed from E.
"""

from __future__ import annotations

import math

from numba import prange

from sim.kernels import PARALLEL_BLOCK, kernel, parallel_kernel
from sim.kernels.links import (
    LOAD_FORCE_NEG,
    LOAD_MOMENT_POS,
    LOAD_STRAIN,
    PARAMETER_AXIAL_STIFFNESS,
    STRAIN_LIMIT,
)
from sim.kernels.quaternion import rotate
from sim.kernels.voxels import FIX_X


@kernel
def voxel_strains(model, state, loads, voxel_strain, start, stop):
    """Write the strain along x, y, z of voxels start..stop into `voxel_strain` (n, 3) from their
    links' axial strains (`loads` row `LOAD_STRAIN`); broken links count as absent."""
    for i in range(start, stop):
        tension_sum = 0.0
        all_in_tension = True
        for axis in range(3):
            total = 0.0
            links = 0
            for side in range(2):
                link = model.voxel_link[i, 2 * axis + side]
                if link >= 0 and not state.link_broken[link]:
                    total += loads[LOAD_STRAIN, link]
                    links += 1
            held = (model.voxel_fixed_dof[i] & (FIX_X << axis)) != 0
            held = held or model.voxel_external_force[i, axis] != 0.0
            in_tension = links == 2 or (links == 1 and held)
            voxel_strain[i, axis] = total / links if links else 0.0
            if in_tension:
                tension_sum += voxel_strain[i, axis]
            else:
                all_in_tension = False
                voxel_strain[i, axis] = math.nan  # marks the axis for the Poisson strain below
        if not all_in_tension:
            contraction = (1.0 + tension_sum) ** (-model.voxel_poisson_ratio[i]) - 1.0
            for axis in range(3):
                if math.isnan(voxel_strain[i, axis]):
                    voxel_strain[i, axis] = contraction


@kernel
def curve_stress(strains, stresses, points, youngs, strain):
    """σ (Pa) of a piecewise-linear curve at `strain`: E·ε in compression and on the first
    segment, then interpolated, extrapolated past the last point along the last segment."""
    if points < 3 or strain <= strains[1]:
        return youngs * strain
    for j in range(2, points):
        if strain <= strains[j] or j == points - 1:
            share = (strain - strains[j - 1]) / (strains[j] - strains[j - 1])
            return stresses[j - 1] + share * (stresses[j] - stresses[j - 1])
    return youngs * strain  # unreachable


@kernel
def uniaxial_stress(model, state, link, strain):
    """The axial stress (Pa) of `link` at `strain` without volume effects, with its plastic set;
    updates the link's largest strain and offset when it goes beyond the largest so far."""
    youngs = model.link_youngs_modulus[link]
    points = model.link_curve_points[link]
    if points == 0:
        return youngs * strain
    if strain > state.link_max_strain[link]:
        stress = curve_stress(
            model.link_curve_strain[link], model.link_curve_stress[link], points, youngs, strain
        )
        state.link_max_strain[link] = strain
        state.link_strain_offset[link] = strain - stress / youngs
        return stress
    return youngs * (strain - state.link_strain_offset[link])


@kernel
def permuted_axes(model, link):
    """The world axes that play the link's permuted x, y, z (a cyclic shift; links.py)."""
    first = model.link_axis[link]
    return first, (first + 1) % 3, (first + 2) % 3


@kernel
def link_offset(model, state, link):
    """x_pos − x_neg of `link` in its permuted axes (m), read from the state (the link stage
    may not keep a copy: `links.STATE_READING_LINKS`)."""
    n, p = model.link_voxel_neg[link], model.link_voxel_pos[link]
    i0, i1, i2 = permuted_axes(model, link)
    x = state.voxel_position
    return x[p, i0] - x[n, i0], x[p, i1] - x[n, i1], x[p, i2] - x[n, i2]


@kernel
def still_exploded(model, state, loads, link):
    """1 if `evaluate_links` counted `link` as exploded (the same test), else 0."""
    n = model.link_voxel_neg[link]
    i0, i1, i2 = permuted_axes(model, link)
    q = state.voxel_orientation
    rx, ry, rz = link_offset(model, state, link)
    ux, _, _ = rotate(q[n, 0], -q[n, i0 + 1], -q[n, i1 + 1], -q[n, i2 + 1], rx, ry, rz)
    length = math.sqrt(rx * rx + ry * ry + rz * rz)
    return 0 if abs(loads[LOAD_STRAIN, link]) < STRAIN_LIMIT and length + ux > 0.0 else 1


@kernel
def material_loads(model, state, parameters, loads, voxel_strain, start, stop):
    """Replace the axial force of links start..stop by their constitutive one (see the module),
    break the links that fail, and zero the loads of broken links. Return how many broken links
    `evaluate_links` counted as exploded (they carry nothing, so they are not) and how many
    links broke now (the self-colliding kernel then changes its structure: sim.advance)."""
    a = model.voxel_size_m
    exploded_broken = 0
    broke = 0
    last = model.link_voxel_neg.shape[0] - 1
    for link in range(start, stop):
        if not state.link_broken[link]:
            strain = loads[LOAD_STRAIN, link]
            stress = uniaxial_stress(model, state, link, strain)
            area = model.link_area[link]
            if model.poisson_enabled:
                nu = model.link_poisson_ratio[link]
                n, p = model.link_voxel_neg[link], model.link_voxel_pos[link]
                axis = model.link_axis[link]
                t1, t2 = (axis + 1) % 3, (axis + 2) % 3
                transverse = 0.5 * (
                    voxel_strain[n, t1]
                    + voxel_strain[n, t2]
                    + voxel_strain[p, t1]
                    + voxel_strain[p, t2]
                )
                stress = model.link_constrained_modulus[link] * (
                    (1.0 - nu) * stress / model.link_youngs_modulus[link] + nu * transverse
                )
                area = (
                    0.5
                    * a
                    * a
                    * (
                        (1.0 + voxel_strain[n, t1]) * (1.0 + voxel_strain[n, t2])
                        + (1.0 + voxel_strain[p, t1]) * (1.0 + voxel_strain[p, t2])
                    )
                )
            if stress > model.link_failure_stress[link] or strain > model.link_failure_strain[link]:
                state.link_broken[link] = True
                broke += 1
            else:
                change = stress * area - parameters[PARAMETER_AXIAL_STIFFNESS, link] * strain
                rx, ry, rz = link_offset(model, state, link)
                along = change / math.sqrt(rx * rx + ry * ry + rz * rz)
                loads[LOAD_FORCE_NEG, link] += along * rx
                loads[LOAD_FORCE_NEG + 1, link] += along * ry
                loads[LOAD_FORCE_NEG + 2, link] += along * rz
                continue
        for row in range(LOAD_MOMENT_POS + 3):
            loads[row, link] = 0.0
        # The link tables' padding columns repeat the last link (`links.link_tables`), and
        # `evaluate_links` counted each copy.
        copies = 1 + loads.shape[1] - model.link_voxel_neg.shape[0] if link == last else 1
        exploded_broken += copies * still_exploded(model, state, loads, link)
    return exploded_broken, broke


@kernel
def material_stage(model, state, tables, voxel_strain):
    """The material stage of one substep, after the link stage on `tables` (`LinkTables`);
    returns what `material_loads` returns."""
    if model.poisson_enabled:
        voxel_strains(model, state, tables.loads, voxel_strain, 0, model.voxel_mass.shape[0])
    links = model.link_voxel_neg.shape[0]
    return material_loads(model, state, tables.parameters, tables.loads, voxel_strain, 0, links)


@parallel_kernel
def material_stage_parallel(model, state, tables, voxel_strain):
    """`material_stage` on all numba threads, a block of `PARALLEL_BLOCK` voxels, then links, at
    a time: every voxel and link writes only its own rows, and the counts are integer sums, so
    it gives the serial stage's bits."""
    if model.poisson_enabled:
        voxels = model.voxel_mass.shape[0]
        for block in prange((voxels + PARALLEL_BLOCK - 1) // PARALLEL_BLOCK):
            start = block * PARALLEL_BLOCK
            stop = min(start + PARALLEL_BLOCK, voxels)
            voxel_strains(model, state, tables.loads, voxel_strain, start, stop)
    links = model.link_voxel_neg.shape[0]
    exploded_broken = 0
    broke = 0
    for block in prange((links + PARALLEL_BLOCK - 1) // PARALLEL_BLOCK):
        start = block * PARALLEL_BLOCK
        stop = min(start + PARALLEL_BLOCK, links)
        block_exploded, block_broke = material_loads(
            model, state, tables.parameters, tables.loads, voxel_strain, start, stop
        )
        exploded_broken += block_exploded
        broke += block_broke
    return exploded_broken, broke
