"""voxplore's voxel soft-body physics (a Voxelyze-class engine in numba).

Description → model → state, plus a separate control::

    from sim import advance, build_model, initial_state
    from sim.scenes import benchmark_block, benchmark_wave

    model = build_model(benchmark_block((12, 3, 2)))   # immutable arrays
    state = initial_state(model)                       # the only thing that changes
    samples = advance(model, state, benchmark_wave(), duration_s=2.0, sample_interval_s=0.01)
"""

from sim.advance import Samples, advance
from sim.control import Control, hold, step_to, travelling_wave
from sim.description import (
    BoundaryCondition,
    Environment,
    LoadProfile,
    Material,
    RobotDescription,
    block,
)
from sim.errors import (
    DescriptionError,
    RobotFileError,
    SimError,
    SimInputError,
    SimulationDiverged,
    SimulationStopped,
)
from sim.model import VoxelModel, build_model, recommended_time_step
from sim.state import (
    VoxelState,
    broken_link_count,
    centre_of_mass,
    initial_state,
    kinetic_energy,
)

__all__ = [
    "BoundaryCondition",
    "Control",
    "DescriptionError",
    "Environment",
    "LoadProfile",
    "Material",
    "RobotDescription",
    "RobotFileError",
    "Samples",
    "SimError",
    "SimInputError",
    "SimulationDiverged",
    "SimulationStopped",
    "VoxelModel",
    "VoxelState",
    "advance",
    "block",
    "broken_link_count",
    "build_model",
    "centre_of_mass",
    "hold",
    "initial_state",
    "kinetic_energy",
    "recommended_time_step",
    "step_to",
    "travelling_wave",
]
