"""Voxel–voxel self-collision (specs/physics.md §1.8), a separate pass of the substep (`collide`,
after the link forces, before the voxel stage) that only the interval kernel of a model with
`self_collision_enabled` runs; the kernel of any other model is built on `no_collision`.

Contact model. Every surface voxel (one with a free face) is a sphere of radius
`COLLISION_RADIUS` × its rest size (a·rest scale). Two spheres of the same world that overlap by
δ = r_i + r_j − d (d the distance of the centres) push each other apart along the centre line
with F = k·δ − c·v_n (never pulling), where k is the harmonic mean of the two voxels' contact
stiffness k_p = 2·E·a (the floor's), c the mean of their collision damping 2ζ√(m·E·a) and
v_n the rate at which the centres approach. Two voxels that were face neighbours on the lattice
(the ends of a broken link: the only face neighbours a listed pair can be) touch at their faces
instead, at the mean of their rest sizes (`face_neighbours`): the spheres' 1.25·a would overlap
them by a/4 the moment their link breaks and kick the pieces apart with energy that no physics
gave them, while at the faces a break leaves them just touching (a·(1 + ε) apart, ε the strain
it broke at), and pushed back together they stop where the faces meet. The pair's forces are
equal and opposite, so the pass conserves linear momentum (to round-off). It writes each
voxel's contact force into
`CollisionScratch.contact_force`, which the voxel stage (`sim.kernels.voxels.integrate_voxels`)
adds to the voxel's force sum: a contact force is a force like the link loads, so it counts in
the floor's friction test (a push above μ_s·N breaks static friction, one below it is held).

Excluded pairs. Voxels at most `EXCLUDED_LINKS` links apart through the structure never collide
(graph distance, not lattice distance): their spacing is the structure's own business, and
even a chain of 5 links must bend by more than 180° over its length before its ends come within
the contact distance 1.25·a, whereas a face neighbour (1 link, distance a) or an edge neighbour
(2 links, √2·a, 1.41·a) at rest, or one a bend brings nearer, would otherwise be pushed apart and
stiffen ordinary bending. Lattice distance would also exclude the facing arms of a hairpin that
lie two lattice steps but many links apart, exactly the voxels that must collide. Graph distance
≥ lattice distance, so a pair more than `EXCLUDED_LINKS` lattice steps apart needs no look-up.

Broad phase, linear in the number of surface voxels: a spatial hash grid of cell
h = 2·r_max + margin builds a candidate (Verlet) list of the pairs closer than
r_i + r_j + margin; it is rebuilt only when some surface voxel has moved, plus grown in radius,
more than margin/2 since the last build, so that no pair outside the list can touch before the
next build. A substep with an unchanged list costs one pass over the surface voxels (the
rebuild test) plus one over the listed pairs. The list is kept sorted (i, then j), and only
touching pairs contribute: the forces, and so the result, do not depend on when the list was
rebuilt (or on chunking, or on how an interval is split into `advance` calls).

Fracture. A broken link (`VoxelState.link_broken`, sim.kernels.materials) counts as absent:
the surface is the voxels with a free face or a broken link, and the exclusion's graph
distance runs through unbroken links only, so the pieces a break separates collide with each
other, and the voxels it frees are on the surface. The surface list and the exclusion table
are those of the state's broken set. When a link breaks during a substep, the interval kernel
finishes that substep and returns (`sim.advance.LINK_BROKEN`, the substep count in
`break_substep`); the Python shell lends the scratch of the new broken set and goes on from
the next substep, as at a chunk boundary. So the new structure applies from the next substep
on whatever the chunking, and models that never break pay nothing for it (nor do models
without self-collision: their kernel has no such return).

Scratch kept per model. The exclusion table and the surface list depend on the model's
structure and the broken set alone and are built once per model and broken set
(`collision_scratch` caches them, keyed by the identity of the model arrays they come from;
the intact structure's for the model's life, the last `BROKEN_STRUCTURES_KEPT` broken sets'
besides); the mutable part (the pair list, its capacity, the hash grid, the positions of the
last build) is lent to one `advance` call at a time and given back at its end, however it
ends (`release_collision_scratch`), so the next call goes on with the same list and capacity.
That is safe for any state: the rebuild test compares the state with the positions the list
was built at, whatever state that was, and the result does not depend on the list (after a
diverged call, whose positions may not be finite, the list is marked stale instead).
"""

from __future__ import annotations

import math
import weakref
from collections import OrderedDict
from typing import NamedTuple

import numpy as np

from sim.kernels import kernel
from sim.model import VoxelModel

COLLISION_RADIUS = 0.625
"""Contact sphere radius as a fraction of the voxel's rest size (Voxelyze's)."""

EXCLUDED_LINKS = 5
"""Pairs at most this many links apart through the structure do not collide."""

MAX_WITHIN_EXCLUSION = 231
"""Lattice points within `EXCLUDED_LINKS` = 5 steps of a point, itself included
(1 + 6 + 18 + 38 + 66 + 102): the most voxels one exclusion search can reach."""

EXCLUSION_OFFSETS = np.array(
    [
        (dx, dy, dz)
        for dx in range(-EXCLUDED_LINKS, EXCLUDED_LINKS + 1)
        for dy in range(-EXCLUDED_LINKS, EXCLUDED_LINKS + 1)
        for dz in range(-EXCLUDED_LINKS, EXCLUDED_LINKS + 1)
        if abs(dx) + abs(dy) + abs(dz) <= EXCLUDED_LINKS
    ],
    dtype=np.int64,
)
"""(MAX_WITHIN_EXCLUSION, 3) lattice offsets within `EXCLUDED_LINKS` steps."""

_SPAN = 2 * EXCLUDED_LINKS + 1
OFFSET_INDEX = -np.ones((_SPAN, _SPAN, _SPAN), dtype=np.int64)
"""Row of `EXCLUSION_OFFSETS` of each offset + `EXCLUDED_LINKS` (-1 beyond the range)."""
OFFSET_INDEX[tuple((EXCLUSION_OFFSETS + EXCLUDED_LINKS).T)] = np.arange(len(EXCLUSION_OFFSETS))

MARGIN_VOXELS = 1.0
"""The Verlet margin as a fraction of the lattice pitch a: a larger one lists more pairs, a
smaller one rebuilds more often."""

PAIRS_PER_SURFACE_VOXEL = 4
"""Initial capacity of the pair list per surface voxel (it grows when needed)."""

BROKEN_STRUCTURES_KEPT = 8
"""Surface lists and exclusion tables of broken sets kept per model, besides the intact one's
(the most recently used: a fracturing run goes through its broken sets one after another)."""

# Multipliers of the cell hash (large primes; int64 products wrap, which is fine for a hash).
_HASH_X, _HASH_Y, _HASH_Z, _HASH_WORLD = 73_856_093, 19_349_663, 83_492_791, 2_654_435_761


class CollisionScratch(NamedTuple):
    """Scratch of the collision pass, lent to one `advance` call at a time (`collision_scratch`).
    n voxels, s surface voxels, b buckets.

    Attributes:
        surface (s,) int: voxel index of each surface voxel (shared by the model's scratches,
            read only).
        excluded (s, MAX_WITHIN_EXCLUSION) bool: whether the surface voxel at each lattice
            offset of `EXCLUSION_OFFSETS` is at most `EXCLUDED_LINKS` links away (a pair is
            excluded in one look-up; shared, read only).
        built_position (s, 3) m: positions at the last build of the pair list.
        built_radius (s,) m: contact radii at the last build.
        cell (s, 3) int: hash grid cell of each surface voxel at the last build.
        bucket_start (b + 1,) int; bucket_fill (b,) int; bucket_entry (s,) int: the surface
            voxels of each hash bucket, in `bucket_entry[bucket_start[k]:bucket_start[k + 1]]`.
        candidates (s,) int: the partners found for one voxel during a build.
        contact_force (n, 3) N: each voxel's contact force of the current substep (nonzero
            on surface voxels only), read by the voxel stage.
        pair_count (1,) int: listed pairs.
        built_capacity (1,) int: rows of the pair array the list was built in (0 = none yet;
            a different array, e.g. the initial one after the list grew, means rebuild; more
            rows than `pairs` has: the list outgrew it, see `keep_pair_capacity`).
        margin_m (1,) m: the Verlet margin.
        break_substep (1,) int: the interval's substeps done when the kernel returned
            `sim.advance.LINK_BROKEN` (a link broke in the last of them).
        pairs (p, 2) int: the pair array (surface indices i < j) a kernel call starts with; the
            list grows in a new array, whose capacity `keep_pair_capacity` keeps.
    """

    surface: np.ndarray
    excluded: np.ndarray
    built_position: np.ndarray
    built_radius: np.ndarray
    cell: np.ndarray
    bucket_start: np.ndarray
    bucket_fill: np.ndarray
    bucket_entry: np.ndarray
    candidates: np.ndarray
    contact_force: np.ndarray
    pair_count: np.ndarray
    built_capacity: np.ndarray
    margin_m: np.ndarray
    break_substep: np.ndarray
    pairs: np.ndarray


def surface_voxels(model: VoxelModel, link_broken: np.ndarray | None = None) -> np.ndarray:
    """Indices of the voxels with at least one free face (no link in some slot, or a link of
    `link_broken` (k,) bool, None for none broken)."""
    free = model.voxel_link < 0
    if link_broken is not None and link_broken.any():
        free |= link_broken[np.maximum(model.voxel_link, 0)]
    return np.flatnonzero(free.any(axis=1)).astype(np.int64)


_NO_COLLISION = CollisionScratch(
    surface=np.zeros(0, np.int64),
    excluded=np.zeros((0, MAX_WITHIN_EXCLUSION), dtype=np.bool_),
    built_position=np.zeros((0, 3)),
    built_radius=np.zeros(0),
    cell=np.zeros((0, 3), dtype=np.int64),
    bucket_start=np.zeros(3, dtype=np.int64),
    bucket_fill=np.zeros(2, dtype=np.int64),
    bucket_entry=np.zeros(0, dtype=np.int64),
    candidates=np.zeros(0, dtype=np.int64),
    contact_force=np.zeros((0, 3)),
    pair_count=np.zeros(1, dtype=np.int64),
    built_capacity=np.zeros(1, dtype=np.int64),
    margin_m=np.zeros(1),
    break_substep=np.zeros(1, dtype=np.int64),
    pairs=np.zeros((16, 2), dtype=np.int64),
)
"""The scratch of a model without self-collision: its kernel never touches it (all empty,
shared by every such model)."""


class _Structure:
    """What the scratches of one model and broken set share (the surface list and exclusion
    table, built once) and those of its scratches not lent out now."""

    def __init__(self, model: VoxelModel, link_broken: np.ndarray) -> None:
        self.surface = surface_voxels(model, link_broken)
        count = self.surface.size
        self.excluded = np.zeros((count, MAX_WITHIN_EXCLUSION), dtype=np.bool_)
        if count:
            is_surface = np.zeros(model.voxel_count, dtype=np.bool_)
            is_surface[self.surface] = True
            exclusion_lists(
                model.voxel_link,
                link_broken,
                model.link_voxel_neg,
                model.link_voxel_pos,
                model.voxel_grid_index,
                self.surface,
                is_surface,
                self.excluded,
            )
        self.free: list[CollisionScratch] = []


class _ModelScratches:
    """The structures of one colliding model: the intact one (built on first use) and those of
    the last `BROKEN_STRUCTURES_KEPT` broken sets used, by their packed bits."""

    def __init__(self, sources: tuple[np.ndarray, ...]) -> None:
        self.sources = tuple(weakref.ref(array) for array in sources)
        self.intact: _Structure | None = None
        self.broken: OrderedDict[bytes, _Structure] = OrderedDict()

    def describes(self, sources: tuple[np.ndarray, ...]) -> bool:
        """Whether these are still the arrays the entry was built from (an id may be reused
        once an array is freed)."""
        return all(ref() is array for ref, array in zip(self.sources, sources, strict=True))

    def structure(self, model: VoxelModel, link_broken: np.ndarray | None) -> _Structure:
        """The structure of `link_broken` (None: none broken), built if not kept."""
        if link_broken is None or not link_broken.any():
            if self.intact is None:
                self.intact = _Structure(model, np.zeros(model.link_count, dtype=np.bool_))
            return self.intact
        key = np.packbits(link_broken.astype(np.bool_)).tobytes()
        found = self.broken.get(key)
        if found is None:
            found = _Structure(model, link_broken.astype(np.bool_))
            self.broken[key] = found
            while len(self.broken) > BROKEN_STRUCTURES_KEPT:
                self.broken.popitem(last=False)
        else:
            self.broken.move_to_end(key)
        return found

    def owner(self, scratch: CollisionScratch) -> _Structure | None:
        """The kept structure `scratch` was made on, if any."""
        for structure in (self.intact, *self.broken.values()):
            if structure is not None and structure.surface is scratch.surface:
                return structure
        return None


_SCRATCHES: dict[tuple[object, ...], _ModelScratches] = {}
"""The colliding models' shared scratch, by `_scratch_key`."""


def _scratch_sources(model: VoxelModel) -> tuple[np.ndarray, ...]:
    """The model arrays a collision scratch depends on: the structure (surface, exclusion) and
    what decides which pairs are listed (lattice coordinates, worlds)."""
    return (
        model.voxel_link,
        model.link_voxel_neg,
        model.link_voxel_pos,
        model.voxel_grid_index,
        model.voxel_world,
    )


def _scratch_key(model: VoxelModel) -> tuple[object, ...]:
    # The model's arrays are its identity (a NamedTuple of arrays has no hash of its own, and a
    # model's arrays are never written); the pitch sets the radii and the margin.
    return (*(id(array) for array in _scratch_sources(model)), model.voxel_size_m)


def _shared_scratch(model: VoxelModel) -> _ModelScratches:
    key = _scratch_key(model)
    sources = _scratch_sources(model)
    entry = _SCRATCHES.get(key)
    if entry is None or not entry.describes(sources):
        entry = _ModelScratches(sources)
        _SCRATCHES[key] = entry
        for array in sources:  # forget the entry with the model (and before an id is reused)
            weakref.finalize(array, _forget, key, entry)
    return entry


def _forget(key: tuple[object, ...], entry: _ModelScratches) -> None:
    if _SCRATCHES.get(key) is entry:
        del _SCRATCHES[key]


def _new_scratch(model: VoxelModel, shared: _Structure) -> CollisionScratch:
    count = shared.surface.size
    buckets = 1 << max(1, 2 * count - 1).bit_length()  # a power of two ≥ 2·s
    return CollisionScratch(
        surface=shared.surface,
        excluded=shared.excluded,
        built_position=np.zeros((count, 3)),
        built_radius=np.zeros(count),
        cell=np.zeros((count, 3), dtype=np.int64),
        bucket_start=np.zeros(buckets + 1, dtype=np.int64),
        bucket_fill=np.zeros(buckets, dtype=np.int64),
        bucket_entry=np.zeros(count, dtype=np.int64),
        candidates=np.zeros(count, dtype=np.int64),
        contact_force=np.zeros((model.voxel_count, 3)),
        pair_count=np.zeros(1, dtype=np.int64),
        built_capacity=np.zeros(1, dtype=np.int64),
        margin_m=np.array([MARGIN_VOXELS * model.voxel_size_m]),
        break_substep=np.zeros(1, dtype=np.int64),
        pairs=np.zeros((PAIRS_PER_SURFACE_VOXEL * count + 16, 2), dtype=np.int64),
    )


def collision_scratch(model: VoxelModel, link_broken: np.ndarray | None = None) -> CollisionScratch:
    """A scratch of the collision pass for one `advance` call, lent until
    `release_collision_scratch` gives it back: one the model's last call with this broken set
    (`link_broken` (k,) bool, the state's; None for none broken) gave back (its pair list and
    capacity go on), else a new one on the surface list and exclusion table of the model
    without the broken links (built on first use). `_NO_COLLISION` when the model does not
    collide. Each caller at a time gets its own mutable part, so threads may advance states of
    one model at the same time."""
    if not model.self_collision_enabled:
        return _NO_COLLISION
    structure = _shared_scratch(model).structure(model, link_broken)
    try:
        return structure.free.pop()
    except IndexError:  # none given back yet, or all lent out now
        return _new_scratch(model, structure)


def release_collision_scratch(
    model: VoxelModel, scratch: CollisionScratch, list_stale: bool = False
) -> None:
    """Give `collision_scratch(model)`'s scratch back for the model's next `advance` call;
    `list_stale`: its pair list is not to be trusted (the call diverged: the positions it was
    built at may not be finite), so the next call rebuilds it (the exclusion table stays)."""
    if scratch is _NO_COLLISION:
        return
    shared = _SCRATCHES.get(_scratch_key(model))
    structure = None if shared is None else shared.owner(scratch)
    if structure is not None:  # else the structure was dropped: so is its scratch
        kept = keep_pair_capacity(scratch)
        if list_stale:
            kept.built_capacity[0] = 0
        structure.free.append(kept)


def keep_pair_capacity(scratch: CollisionScratch) -> CollisionScratch:
    """The scratch after a kernel call, with a pair array of the capacity the list grew to
    during the call if it outgrew `scratch.pairs` (the grown array itself stays in the kernel),
    so that the next call does not grow it again. The new array holds no list yet: its first
    pass rebuilds it, which changes no result."""
    capacity = int(scratch.built_capacity[0])
    if capacity <= scratch.pairs.shape[0]:
        return scratch
    scratch.built_capacity[0] = 0
    return scratch._replace(pairs=np.zeros((capacity, 2), dtype=np.int64))


@kernel
def exclusion_lists(
    voxel_link,
    link_broken,
    link_voxel_neg,
    link_voxel_pos,
    grid_index,
    surface,
    is_surface,
    excluded,
):
    """For each surface voxel, mark the lattice offsets of the other surface voxels at most
    `EXCLUDED_LINKS` links away (a breadth-first search through the unbroken links; a voxel
    that few links away is that few lattice steps away, so its offset is in
    `EXCLUSION_OFFSETS`)."""
    voxels = voxel_link.shape[0]
    stamp = np.full(voxels, -1, dtype=np.int64)  # the search that last reached each voxel
    depth = np.zeros(voxels, dtype=np.int64)
    queue = np.zeros(MAX_WITHIN_EXCLUSION, dtype=np.int64)
    for s in range(surface.shape[0]):
        origin = surface[s]
        stamp[origin] = s
        depth[origin] = 0
        queue[0] = origin
        head, tail = 0, 1
        while head < tail:
            voxel = queue[head]
            head += 1
            if voxel != origin and is_surface[voxel]:
                dx = grid_index[voxel, 0] - grid_index[origin, 0] + EXCLUDED_LINKS
                dy = grid_index[voxel, 1] - grid_index[origin, 1] + EXCLUDED_LINKS
                dz = grid_index[voxel, 2] - grid_index[origin, 2] + EXCLUDED_LINKS
                excluded[s, OFFSET_INDEX[dx, dy, dz]] = True
            if depth[voxel] == EXCLUDED_LINKS:
                continue
            for slot in range(voxel_link.shape[1]):
                link = voxel_link[voxel, slot]
                if link < 0 or link_broken[link]:
                    continue
                neg, pos = link_voxel_neg[link], link_voxel_pos[link]
                other = pos if neg == voxel else neg
                if stamp[other] != s:
                    stamp[other] = s
                    depth[other] = depth[voxel] + 1
                    queue[tail] = other
                    tail += 1


@kernel
def _bucket(cx, cy, cz, world, mask):
    return ((cx * _HASH_X) ^ (cy * _HASH_Y) ^ (cz * _HASH_Z) ^ (world * _HASH_WORLD)) & mask


@kernel
def _needs_rebuild(model, state, scratch):
    """Whether some surface voxel moved plus grew in radius by more than half the margin since
    the last build (then a pair outside the list may touch)."""
    reach = COLLISION_RADIUS * model.voxel_size_m
    x = state.voxel_position
    built = scratch.built_position
    # Branch-free (the loop vectorises): the largest move plus growth of any surface voxel.
    largest = 0.0
    for s in range(scratch.surface.shape[0]):
        voxel = scratch.surface[s]
        growth = max(0.0, reach * state.voxel_rest_scale[voxel] - scratch.built_radius[s])
        dx = x[voxel, 0] - built[s, 0]
        dy = x[voxel, 1] - built[s, 1]
        dz = x[voxel, 2] - built[s, 2]
        largest = max(largest, math.sqrt(dx * dx + dy * dy + dz * dz) + growth)
    return largest > 0.5 * scratch.margin_m[0]


@kernel
def _insertion_sort(values, count):
    for k in range(1, count):
        value = values[k]
        m = k - 1
        while m >= 0 and values[m] > value:
            values[m + 1] = values[m]
            m -= 1
        values[m + 1] = value


@kernel
def build_pairs(model, state, scratch, pairs):
    """Rebuild the candidate list: the non-excluded same-world pairs of surface voxels closer
    than r_i + r_j + margin, sorted by (i, j). Returns the pair array (a new, larger one when
    the list outgrew `pairs`)."""
    surface = scratch.surface
    count = surface.shape[0]
    margin = scratch.margin_m[0]
    reach = COLLISION_RADIUS * model.voxel_size_m
    x = state.voxel_position
    world = model.voxel_world
    grid = model.voxel_grid_index
    largest = 0.0
    for s in range(count):
        voxel = surface[s]
        radius = reach * state.voxel_rest_scale[voxel]
        scratch.built_radius[s] = radius
        largest = max(largest, radius)
        for axis in range(3):
            scratch.built_position[s, axis] = x[voxel, axis]
    cell_size = 2.0 * largest + margin
    mask = scratch.bucket_fill.shape[0] - 1
    starts, fill, entry, cell = (
        scratch.bucket_start,
        scratch.bucket_fill,
        scratch.bucket_entry,
        scratch.cell,
    )
    starts[:] = 0
    for s in range(count):
        for axis in range(3):
            cell[s, axis] = math.floor(scratch.built_position[s, axis] / cell_size)
        key = _bucket(cell[s, 0], cell[s, 1], cell[s, 2], world[surface[s]], mask)
        starts[key + 1] += 1
    for key in range(mask + 1):
        starts[key + 1] += starts[key]
        fill[key] = starts[key]
    for s in range(count):  # ascending: each bucket's entries are sorted
        key = _bucket(cell[s, 0], cell[s, 1], cell[s, 2], world[surface[s]], mask)
        entry[fill[key]] = s
        fill[key] += 1

    listed = 0
    candidates = scratch.candidates
    for i in range(count):
        vi = surface[i]
        found = 0
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                for oz in range(-1, 2):
                    cx, cy, cz = cell[i, 0] + ox, cell[i, 1] + oy, cell[i, 2] + oz
                    key = _bucket(cx, cy, cz, world[vi], mask)
                    for k in range(starts[key], starts[key + 1]):
                        j = entry[k]
                        vj = surface[j]
                        if (
                            j <= i
                            or cell[j, 0] != cx
                            or cell[j, 1] != cy
                            or cell[j, 2] != cz
                            or world[vj] != world[vi]
                        ):
                            continue
                        within = scratch.built_radius[i] + scratch.built_radius[j] + margin
                        dx = x[vi, 0] - x[vj, 0]
                        dy = x[vi, 1] - x[vj, 1]
                        dz = x[vi, 2] - x[vj, 2]
                        if dx * dx + dy * dy + dz * dz >= within * within:
                            continue
                        # The lattice offset of j from i (not the cell offset ox, oy, oz).
                        lx = grid[vj, 0] - grid[vi, 0]
                        ly = grid[vj, 1] - grid[vi, 1]
                        lz = grid[vj, 2] - grid[vi, 2]
                        if (
                            abs(lx) + abs(ly) + abs(lz) <= EXCLUDED_LINKS
                            and scratch.excluded[
                                i,
                                OFFSET_INDEX[
                                    lx + EXCLUDED_LINKS, ly + EXCLUDED_LINKS, lz + EXCLUDED_LINKS
                                ],
                            ]
                        ):
                            continue
                        candidates[found] = j
                        found += 1
        _insertion_sort(candidates, found)
        if listed + found > pairs.shape[0]:
            grown = np.zeros((2 * (listed + found), 2), dtype=np.int64)
            grown[:listed] = pairs[:listed]
            pairs = grown
        for k in range(found):
            pairs[listed, 0] = i
            pairs[listed, 1] = candidates[k]
            listed += 1
    scratch.pair_count[0] = listed
    scratch.built_capacity[0] = pairs.shape[0]
    return pairs


@kernel
def face_neighbours(grid_index, first, second):
    """Whether two voxels sit one lattice step apart (`grid_index` (n, 3) their lattice
    coordinates): in a listed pair, the two ends of a broken link."""
    steps = 0
    for axis in range(3):
        steps += abs(grid_index[first, axis] - grid_index[second, axis])
    return steps == 1


@kernel
def contact_forces(model, state, scratch, pairs):
    """Each voxel's contact force (N) of this substep into `scratch.contact_force`: the sum over
    the touching listed pairs, in list order, all from the state at the start of the pass,
    equal and opposite."""
    surface = scratch.surface
    force = scratch.contact_force
    for s in range(surface.shape[0]):  # last substep's forces (only surface voxels have any)
        voxel = surface[s]
        force[voxel, 0] = 0.0
        force[voxel, 1] = 0.0
        force[voxel, 2] = 0.0
    x = state.voxel_position
    p = state.voxel_linear_momentum
    reach = COLLISION_RADIUS * model.voxel_size_m
    listed = scratch.pair_count[0]
    for q in range(listed):
        i, j = pairs[q, 0], pairs[q, 1]
        vi, vj = surface[i], surface[j]
        rest_sum = state.voxel_rest_scale[vi] + state.voxel_rest_scale[vj]
        touch = reach * rest_sum
        dx = x[vi, 0] - x[vj, 0]
        dy = x[vi, 1] - x[vj, 1]
        dz = x[vi, 2] - x[vj, 2]
        distance_sq = dx * dx + dy * dy + dz * dz
        if distance_sq >= touch * touch or distance_sq == 0.0:
            continue
        if face_neighbours(model.voxel_grid_index, vi, vj):  # they touch at their faces
            touch = 0.5 * model.voxel_size_m * rest_sum
            if distance_sq >= touch * touch:
                continue
        distance = math.sqrt(distance_sq)
        nx, ny, nz = dx / distance, dy / distance, dz / distance  # from j to i
        mi, mj = model.voxel_inverse_mass[vi], model.voxel_inverse_mass[vj]
        approach = -(
            (p[vi, 0] * mi - p[vj, 0] * mj) * nx
            + (p[vi, 1] * mi - p[vj, 1] * mj) * ny
            + (p[vi, 2] * mi - p[vj, 2] * mj) * nz
        )
        ki, kj = model.voxel_floor_stiffness[vi], model.voxel_floor_stiffness[vj]
        stiffness = 2.0 * ki * kj / (ki + kj)
        damping = 0.5 * (model.voxel_collision_damping[vi] + model.voxel_collision_damping[vj])
        push = stiffness * (touch - distance) + damping * approach
        if push <= 0.0:
            continue
        force[vi, 0] += push * nx
        force[vi, 1] += push * ny
        force[vi, 2] += push * nz
        force[vj, 0] -= push * nx
        force[vj, 1] -= push * ny
        force[vj, 2] -= push * nz


@kernel
def collide(model, state, scratch, pairs):
    """The collision pass of one substep: rebuild the candidate list if it may be stale, then
    write the contact forces for the voxel stage. Returns the pair array to pass to the next
    substep."""
    if pairs.shape[0] != scratch.built_capacity[0] or _needs_rebuild(model, state, scratch):
        pairs = build_pairs(model, state, scratch, pairs)
    contact_forces(model, state, scratch, pairs)
    return pairs
