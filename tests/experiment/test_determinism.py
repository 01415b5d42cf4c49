"""Same seed, same run, whatever the numba cache holds.

Each run is a short inchworm exploration in a fresh Python process with its own numba cache
folder: empty (every kernel compiled in that process), the same folder again (every kernel loaded
from the cache), and empty again with the controller's kernels compiled before the physics was
even imported. The recorded arrays must agree bit for bit. They used to differ from the first step
(1e-16) between a cold and a warm cache: the JIT bound the calls of the interval kernel to other
compiled copies of the link and voxel kernels (see `sim.kernels.SelfContainedLibrary`).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from tests.conftest import REPO_ROOT

CHILD = """
import sys
import numpy as np
if sys.argv[2] == "controller-first":
    from controller.tipi import TipiController
    controller = TipiController(2, 1)
    for _ in range(25):  # past the warm-up calls: the learning path compiles too
        controller.step(np.array([0.1, -0.1]))
    assert "sim.kernels" not in sys.modules
from experiment.explore import ExploreSettings, run_exploration
record = run_exploration(
    ExploreSettings(robot="inchworm", steps=10, control_interval_s=0.5, seed=3)
)
np.savez(
    sys.argv[1],
    time_s=record.time_s,
    motors=record.motors,
    sensors=record.sensors,
    controller_input=record.controller_input,
    com_position_m=record.com_position_m,
    **{"stat " + name: values for name, values in record.stats.items()},
)
"""


def explore(out: Path, cache: Path, order: str = "physics-first") -> dict[str, np.ndarray]:
    """The recorded arrays of one exploration in a new process that uses the cache folder."""
    env = os.environ | {"NUMBA_CACHE_DIR": str(cache)}
    subprocess.run(
        [sys.executable, "-c", CHILD, str(out), order],
        cwd=REPO_ROOT,
        env=env,
        check=True,
        timeout=600,
    )
    with np.load(out) as arrays:
        return {name: arrays[name] for name in arrays.files}


def assert_bitwise_equal(a: dict[str, np.ndarray], b: dict[str, np.ndarray], what: str) -> None:
    assert a.keys() == b.keys()
    for name in a:
        assert a[name].dtype == b[name].dtype and a[name].shape == b[name].shape, name
        if a[name].tobytes() != b[name].tobytes():
            worst = float(np.nanmax(np.abs(a[name] - b[name])))
            pytest.fail(f"{what}: {name} differs (by up to {worst:.3g})")


@pytest.mark.slow
def test_a_cold_and_a_warm_cache_give_the_same_run(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    cold = explore(tmp_path / "cold.npz", cache)
    assert any(cache.rglob("*.nbc")), "the first run filled the cache"
    warm = explore(tmp_path / "warm.npz", cache)
    assert_bitwise_equal(cold, warm, "cold vs warm cache")
    assert np.ptp(cold["motors"]) > 0.0, "the controller moved the motors"
    other_order = explore(tmp_path / "order.npz", tmp_path / "cache2", "controller-first")
    assert_bitwise_equal(cold, other_order, "cold, controller compiled first")


@njit(cache=False)
def _long_callee(values):
    # Too long for LLVM to inline into its caller, so the caller calls it by its symbol.
    total = 0.0
    for repeat in range(3):
        for i in range(values.shape[0]):
            total += np.sin(values[i] * repeat) * np.cos(values[i] + repeat) / (1.0 + values[i])
            values[i] = total * 0.5 + np.sqrt(abs(values[i]))
            total -= np.exp(-values[i] * values[i]) * np.tanh(total)
            values[i] += np.log1p(abs(total)) * np.arctan(values[i])
    return total


@njit(cache=False)
def _caller(values):
    return _long_callee(values) + _long_callee(values[::-1].copy())


def test_a_kernel_calls_only_its_own_copies_of_other_kernels() -> None:
    """The mechanism behind the test above, in-process: a caller's module holds the kernels it
    calls with internal linkage, never as weak symbols the JIT may bind to another copy."""
    import sim.kernels  # noqa: F401  (installs the self-contained libraries)

    _caller(np.linspace(0.1, 1.0, 50))
    (ir,) = _caller.inspect_llvm().values()
    defined = [line for line in ir.splitlines() if line.startswith("define")]
    callee = [line for line in defined if "_long_callee" in line]
    assert callee, "the callee is linked into the caller's module"
    assert all(" internal " in line for line in callee), callee
    assert not [line for line in defined if "linkonce_odr" in line and "_ZN" in line], defined
