"""Compile and cache every numba kernel of voxplore once: `python -m server.warmup`.

CI runs it before the tests, so no test pays for compilation. A user never needs it: the
service warms the kernels a session needs by itself (`server.kernels`), and so does
`voxplore explore`.
"""

from __future__ import annotations

from exploration.warmup import warm_up as warm_up_exploration


def warm_up() -> float:
    """Compile the physics (serial and parallel) and controller kernels; return the wall time it
    took (s)."""
    return warm_up_exploration(parallel=True)


if __name__ == "__main__":
    print(f"voxplore kernels compiled and cached in {warm_up():.1f} s")
