"""The links' constitutive model at build time: Poisson's ratio, stress–strain curves, failure.

`link_materials` turns the palette into the per-link arrays that `sim.kernels.materials` reads
(specs/physics.md §1.3, §1.10, §1.11). A link between two materials combines them as two half-links
in series: E and the constrained modulus Ê = E/((1+ν)(1−2ν)) each in series, ν chosen so that
both hold; curves merged point by point (at each stress the link strain is the mean of the two
half-links' strains); the weaker strength (the smaller failure stress or strain).
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import numpy as np

from sim.description import Material, RobotDescription
from sim.errors import DescriptionError

NO_LIMIT = math.inf


class LinkMaterials(NamedTuple):
    """The per-link constitutive arrays and the flags that switch the material stage on. k links,
    P points of the longest curve (at least 1).

    Attributes:
        poisson_enabled: volume effects on and some material with ν ≠ 0.
        material_stage_enabled: `poisson_enabled`, or a link with a curve or a failure limit.
        voxel_poisson_ratio (n,): ν of each voxel's material (0 unless `poisson_enabled`).
        link_poisson_ratio (k,): ν of each link (0 unless `poisson_enabled`).
        link_constrained_modulus (k,) Pa: Ê (= E where ν = 0).
        link_curve_points (k,) int: points of the link's curve, 0 for a linear link.
        link_curve_strain (k, P), link_curve_stress (k, P) Pa: the curve, from (0, 0).
        link_failure_stress (k,) Pa, link_failure_strain (k,): break limits (inf for none).
    """

    poisson_enabled: bool
    material_stage_enabled: bool
    voxel_poisson_ratio: np.ndarray
    link_poisson_ratio: np.ndarray
    link_constrained_modulus: np.ndarray
    link_curve_points: np.ndarray
    link_curve_strain: np.ndarray
    link_curve_stress: np.ndarray
    link_failure_stress: np.ndarray
    link_failure_strain: np.ndarray


def constrained_modulus(youngs_pa: float, poisson_ratio: float) -> float:
    """Ê = E/((1+ν)(1−2ν)) (Pa), the modulus of a laterally constrained strain."""
    return youngs_pa / ((1.0 + poisson_ratio) * (1.0 - 2.0 * poisson_ratio))


def series_poisson_ratio(youngs_pa: float, hat_pa: float) -> float:
    """The ν with E/((1+ν)(1−2ν)) = Ê, the root of 2ν² + ν − (1 − E/Ê) = 0 nearest 0."""
    return (-1.0 + math.sqrt(max(9.0 - 8.0 * youngs_pa / hat_pa, 0.0))) / 4.0


def _inverse(curve: tuple[tuple[float, ...], tuple[float, ...]], stress: float) -> float:
    """The strain at which a rising curve reaches `stress` (extrapolated past its last point)."""
    strains, stresses = curve
    last = len(strains) - 1
    for j in range(1, last + 1):
        if stress <= stresses[j] or j == last:
            share = (stress - stresses[j - 1]) / (stresses[j] - stresses[j - 1])
            return strains[j - 1] + share * (strains[j] - strains[j - 1])
    raise AssertionError("unreachable")


def _linear_curve(material: Material) -> tuple[tuple[float, ...], tuple[float, ...]]:
    return (0.0, 1.0), (0.0, material.youngs_modulus_pa)


def series_curve(
    first: Material, second: Material
) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    """The curve of a link between two materials (None when both are linear): at each stress of
    either curve, the mean of the two half-links' strains."""
    if first == second:
        return first.stress_strain_curve()
    curves = [m.stress_strain_curve() for m in (first, second)]
    if curves[0] is None and curves[1] is None:
        return None
    full = [
        c if c is not None else _linear_curve(m)
        for c, m in zip(curves, (first, second), strict=True)
    ]
    for curve, material in zip(full, (first, second), strict=True):
        if any(b <= a for a, b in itertools.pairwise(curve[1])):
            raise DescriptionError(
                f"material {material.name!r} shares links with material "
                f"{(second if material is first else first).name!r}: a link of two materials "
                "needs stress–strain curves whose stress rises along the whole curve"
            )
    stresses = sorted({s for curve in full for s in curve[1][1:]})
    stresses.append(2.0 * stresses[-1])  # carries the combined slope past the last point
    strains = [0.5 * (_inverse(full[0], s) + _inverse(full[1], s)) for s in stresses]
    return (0.0, *strains), (0.0, *stresses)


def _limit(first: float | None, second: float | None) -> float:
    values = [v for v in (first, second) if v is not None]
    return min(values) if values else NO_LIMIT


def link_materials(
    description: RobotDescription,
    voxel_material: np.ndarray,
    link_voxel_neg: np.ndarray,
    link_voxel_pos: np.ndarray,
    link_youngs: np.ndarray,
) -> LinkMaterials:
    """The constitutive arrays of a robot whose voxels have the 0-based palette indices
    `voxel_material` and whose links join those voxels, with series moduli `link_youngs`."""
    materials = description.materials
    used = sorted(set(voxel_material.tolist()))
    poisson = description.environment.volume_effects_enabled and any(
        materials[m].poisson_ratio != 0.0 for m in used
    )
    ratio = np.array([m.poisson_ratio if poisson else 0.0 for m in materials])
    hat = np.array(
        [constrained_modulus(m.youngs_modulus_pa, r) for m, r in zip(materials, ratio, strict=True)]
    )
    neg_material, pos_material = voxel_material[link_voxel_neg], voxel_material[link_voxel_pos]
    k = link_voxel_neg.size
    link_ratio = np.zeros(k)
    link_hat = link_youngs.copy()
    failure_stress = np.full(k, NO_LIMIT)
    failure_strain = np.full(k, NO_LIMIT)
    curves: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}
    for first, second in sorted(
        set(zip(neg_material.tolist(), pos_material.tolist(), strict=True))
    ):
        links = (neg_material == first) & (pos_material == second)
        a, b = materials[first], materials[second]
        if first == second:
            link_ratio[links] = ratio[first]
            link_hat[links] = hat[first]
        elif poisson:
            combined = 2.0 * hat[first] * hat[second] / (hat[first] + hat[second])
            link_hat[links] = combined
            link_ratio[links] = series_poisson_ratio(float(link_youngs[links][0]), combined)
        failure_stress[links] = _limit(a.failure_stress_pa, b.failure_stress_pa)
        failure_strain[links] = _limit(a.failure_strain, b.failure_strain)
        curve = series_curve(a, b)
        if curve is not None:
            for link in np.flatnonzero(links):
                curves[int(link)] = curve
    points = max((len(c[0]) for c in curves.values()), default=1)
    curve_points = np.zeros(k, dtype=np.int64)
    curve_strain = np.zeros((k, points))
    curve_stress = np.zeros((k, points))
    for index, (strains, stresses) in curves.items():
        curve_points[index] = len(strains)
        curve_strain[index, : len(strains)] = strains
        curve_stress[index, : len(stresses)] = stresses
    nonlinear = bool(curves) or bool(np.isfinite(failure_stress).any())
    nonlinear = nonlinear or bool(np.isfinite(failure_strain).any())
    return LinkMaterials(
        poisson_enabled=bool(poisson),
        material_stage_enabled=bool(poisson or nonlinear),
        voxel_poisson_ratio=ratio[voxel_material] if len(voxel_material) else np.zeros(0),
        link_poisson_ratio=link_ratio,
        link_constrained_modulus=link_hat,
        link_curve_points=curve_points,
        link_curve_strain=curve_strain,
        link_curve_stress=curve_stress,
        link_failure_stress=failure_stress,
        link_failure_strain=failure_strain,
    )
