"""The TiPI controller: time-local predictive information maximisation (Martius, Der & Ay 2013).

Exactly the rule of the reference implementation (the PiMax controller), as specified in
``shared/specs/tipi.md`` §3: the controller ``y = tanh(C x + h)`` acts, then learns the forward
model ``x' ≈ A y + S x + b`` and ascends the gradient of the TiPI of its own sensor stream.

Usage::

    ctrl = TipiController(n_sensors=6, n_motors=3, params=TipiParams(eps_c=0.1))
    motors = ctrl.step(sensors)          # act, then learn
    ctrl.params = ctrl.params.replace(eps_c=0.3)
    ctrl.stats["tipi"]                   # online TiPI estimate after this step

The online estimate is a statistic beside the rule, never read by learning: the Gaussian TiPI
(:mod:`controller.tipi_estimate`) of the last W = max(50, 4n) samples of the **unclipped**
propagated error δx_t and of ξ_t, taken at every call from call 20 + tau − 1 on, with learning
on or off (tipi.md §6, correction). The ±0.1 clip of δx belongs to the learning step only.

The controller adds no noise; put a :mod:`controller.noise` stage in front of it. The step itself
runs in the compiled kernel of :mod:`controller.tipi_kernel` (it releases the GIL); this module
validates input, keeps the state and exposes it. The first step on a machine compiles the
kernel (some seconds; cached on disk afterwards).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from controller import checks
from controller.base import ControllerBase
from controller.errors import ParameterError, StateError
from controller.flat_state import prefixed, unprefixed
from controller.params import Params
from controller.tipi_estimate import windowed_tipi
from controller.tipi_kernel import (
    BUFFER_SIZE,
    ESTIMATE_STEPS_PER_SENSOR,
    KernelParams,
    TipiState,
    initial_state,
    params_vector,
    pseudo_inverse,
    state_views,
    tipi_step,
)

__all__ = ["TipiController", "TipiParams", "TipiState", "pseudo_inverse"]

TAU_MIN, TAU_MAX = 2, BUFFER_SIZE - 1
SMOOTHING_MAX = BUFFER_SIZE - 1


@dataclasses.dataclass(frozen=True)
class TipiParams(Params):
    """Learning parameters of the TiPI controller; defaults are those of tipi.md §4.

    Attributes:
        eps_c: controller learning rate (effective step eps_c / (100 (tau − 1))), ≥ 0.
        eps_a: forward-model learning rate (A, b and, in the extended model, S), ≥ 0.
        sense: factor on the anti-Hebbian (saturation-limiting) term; 1 is the exact gradient.
        damping: cubic pull of C to 1.2·I and of A to I; linear decay of b (and 10× of S).
        causeaware: weight of A⁺ξ added to the action used for model learning, ≥ 0.
        tau: time window in steps, 2..19.
        metric: scale the C and h updates row-wise by 1/g'².
        use_sigma: whiten δx by the running covariance Σ (otherwise use δx itself).
        eps_sigma: rate of the running covariance Σ, in [0, 1].
        factor_h: extra factor on the h learning rate, ≥ 0.
        sensor_smoothing: exponential sensor smoothing with rate 1/sensor_smoothing, 1..19
            (1 = none).
        extended_model: learn S (otherwise S stays 0.05·I, still used in ξ and L).
        exact_gradient: for tau ≥ 3, back-propagate with the exact chain rule (L at t−l+1)
            instead of the reference implementation's L at t−l (pitfall P6). Off = reference.
    """

    eps_c: float = 0.1
    eps_a: float = 0.05
    sense: float = 1.0
    damping: float = 1e-5
    causeaware: float = 0.0
    tau: int = 2
    metric: bool = True
    use_sigma: bool = True
    eps_sigma: float = 0.01
    factor_h: float = 1.0
    sensor_smoothing: int = 1
    extended_model: bool = False
    exact_gradient: bool = False

    def _checked(self) -> dict[str, Any]:
        rates = ("eps_c", "eps_a", "sense", "damping", "causeaware", "factor_h")
        values: dict[str, Any] = {
            name: checks.real_in_range(name, getattr(self, name), low=0.0) for name in rates
        }
        values["eps_sigma"] = checks.real_in_range("eps_sigma", self.eps_sigma, 0.0, 1.0)
        values["tau"] = checks.integer_in_range("tau", self.tau, TAU_MIN, TAU_MAX)
        values["sensor_smoothing"] = checks.integer_in_range(
            "sensor_smoothing", self.sensor_smoothing, 1, SMOOTHING_MAX
        )
        for name in ("metric", "use_sigma", "extended_model", "exact_gradient"):
            values[name] = checks.flag(name, getattr(self, name))
        return values


class TipiController(ControllerBase[TipiParams]):
    """TiPI (PiMax) controller for ``n_sensors`` inputs and ``n_motors`` outputs.

    Each :meth:`step` returns ``tanh(C x + h)`` computed with the parameters left by the previous
    step, then learns from the transition that just completed (from call 20 on, once the ring
    buffers are full). The matrices are exposed as copies; assigning ``C``, ``h``, ``A``, ``b``,
    ``S`` or ``Sigma`` replaces the current value but never the damping targets. Assign a new
    :class:`TipiParams` to ``params`` to change the learning parameters live.
    """

    _params_type = TipiParams
    _params_advice = "; use ctrl.params.replace(name=value) to change values"

    def __init__(
        self,
        n_sensors: int,
        n_motors: int,
        params: TipiParams | None = None,
        init_feedback_strength: float = 1.0,
        initial_C: np.ndarray | None = None,
    ) -> None:
        super().__init__(n_sensors, n_motors, params)
        self._init_feedback_strength = checks.real_in_range(
            "init_feedback_strength", init_feedback_strength
        )
        self._initial_C = None
        if initial_C is not None:
            initial = np.array(initial_C, dtype=np.float64)
            if initial.shape != (self._n_motors, self._n_sensors):
                raise ParameterError(
                    f"initial_C must have shape (n_motors, n_sensors) = "
                    f"({self._n_motors}, {self._n_sensors}), got {initial.shape}"
                )
            if not np.all(np.isfinite(initial)):
                raise ParameterError("initial_C must be finite")
            self._initial_C = initial
        self.reset()

    def _accept_params(self, params: TipiParams) -> None:
        self._kernel_params = params_vector(KernelParams(**params.as_dict()))

    @property
    def calls(self) -> int:
        """Number of steps taken since construction or reset."""
        return int(self._state.calls[0])

    def reset(self) -> None:
        """Back to the initial state (C = initial_C or init_feedback_strength·I, A = I, ...);
        params kept. The damping targets stay the reference's whatever the initial C."""
        flat = initial_state(self._n_sensors, self._n_motors, self._init_feedback_strength)
        if self._initial_C is not None:
            state_views(flat, self._n_sensors, self._n_motors).C[:] = self._initial_C
        self._use(flat)

    def _use(self, flat_state: np.ndarray) -> None:
        # Two flat states: each step advances a copy in the spare one and swaps only on success.
        self._flat, self._spare = flat_state, flat_state.copy()
        self._state = state_views(self._flat, self._n_sensors, self._n_motors)
        self._spare_state = state_views(self._spare, self._n_sensors, self._n_motors)

    def step(self, sensors: np.ndarray) -> np.ndarray:
        """Act on ``sensors`` (n values), learn, and return the motors (m values in (−1, 1)).

        Raises :class:`~controller.errors.SensorError` for a wrong size or non-finite values and
        :class:`~controller.errors.StateError` if learning or the TiPI estimate would produce
        non-finite values; in both cases the controller's state is left exactly as it was.
        """
        x = checks.sensor_vector(sensors, self._n_sensors)
        motors = np.empty(self._n_motors)
        if not tipi_step(self._kernel_params, self._flat, self._spare, x, motors):
            raise StateError(
                "learning or the TiPI estimate produced non-finite values (are the sensor "
                "values far too large?); the controller state was left unchanged. Scale "
                "sensors to roughly unit range"
            )
        self._flat, self._spare = self._spare, self._flat
        self._state, self._spare_state = self._spare_state, self._state
        return motors

    @property
    def stats(self) -> dict[str, float]:
        """Statistics after the last step.

        ``tipi``: online TiPI estimate in nats (tipi.md §6): :func:`windowed_tipi` of the
        :meth:`estimate_window`, the last W = max(50, 4n) samples of the **unclipped** δx_t and
        of ξ_t (one sample per call from call 20 + tau − 1 on, learning on or off); NaN (no
        estimate yet) until the window holds 4n samples. A conditional mutual information: ≥ 0
        up to estimation noise. ``prediction_error``: ‖ξ_t‖; ``delta_x_norm``: ‖δx_t‖
        (clipped, as learning uses it); ``c_norm``, ``h_norm``: Frobenius norms of C and h;
        ``l_max_singular`` and ``l_spectral_radius``: largest singular value and eigenvalue
        modulus of the loop Jacobian L; ``learning``: 1 once learning has started, else 0.
        The ξ, δx and L values are those of the last learning call (zero before call 20).
        """
        state = self._state
        return {
            "tipi": self._tipi_estimate(),
            "prediction_error": float(np.linalg.norm(state.prediction_error)),
            "delta_x_norm": float(np.linalg.norm(state.delta_x)),
            "c_norm": float(np.linalg.norm(state.C)),
            "h_norm": float(np.linalg.norm(state.h)),
            "l_max_singular": float(np.linalg.norm(state.jacobian, 2)),
            "l_spectral_radius": float(np.max(np.abs(np.linalg.eigvals(state.jacobian)))),
            "learning": float(state.calls[0] > BUFFER_SIZE),
        }

    def _tipi_estimate(self) -> float:
        if self.estimate_samples < ESTIMATE_STEPS_PER_SENSOR * self._n_sensors:
            return math.nan  # too few samples for an n×n covariance: no estimate, not a zero
        return windowed_tipi(*self.estimate_window())

    def estimate_window(self) -> tuple[np.ndarray, np.ndarray]:
        """The samples behind ``stats["tipi"]``, oldest first: (T, n) unclipped δx_t and (T, n)
        ξ_t of the last T = min(:attr:`estimate_samples`, W) sampled calls (copies)."""
        state = self._state
        window = state.estimate_delta_x_window.shape[0]
        taken = self.estimate_samples
        order = np.arange(max(taken - window, 0), taken) % window
        return state.estimate_delta_x_window[order], state.estimate_error_window[order]

    @property
    def estimate_samples(self) -> int:
        """Number of samples the TiPI estimate has taken since construction or reset."""
        return int(self._state.estimate_samples[0])

    @property
    def estimate_delta_x(self) -> np.ndarray:
        """The TiPI estimate's last sample of δx_t: propagated through the window like
        :attr:`delta_x` but **not clipped** (copy; zeros before the first sample)."""
        return self._state.estimate_delta_x.copy()

    @property
    def estimate_error(self) -> np.ndarray:
        """ξ_t of the TiPI estimate's last sample (copy; zeros before the first sample). With
        learning on it equals :attr:`prediction_error`; with learning off it is computed the
        same way from the unchanging model."""
        return self._state.estimate_error.copy()

    @property
    def delta_x(self) -> np.ndarray:
        """δx_t of the last learning call, clipped to ±0.1 as learning used it (copy)."""
        return self._state.delta_x.copy()

    @property
    def prediction_error(self) -> np.ndarray:
        """ξ_t = x_t − (A y_{t−1} + S x_{t−1} + b) of the last learning call (copy)."""
        return self._state.prediction_error.copy()

    @property
    def L(self) -> np.ndarray:  # noqa: N802 (the paper's symbol)
        """Loop Jacobian of the last learning call, before that call's updates (copy)."""
        return self._state.jacobian.copy()

    @property
    def C(self) -> np.ndarray:  # noqa: N802 (the paper's symbol)
        """(m, n) controller matrix (copy)."""
        return self._state.C.copy()

    @C.setter
    def C(self, value: np.ndarray) -> None:  # noqa: N802 (the paper's symbol)
        self._state.C[...] = checks.finite_array("C", value, (self._n_motors, self._n_sensors))

    @property
    def h(self) -> np.ndarray:
        """(m,) controller bias (copy)."""
        return self._state.h.copy()

    @h.setter
    def h(self, value: np.ndarray) -> None:
        self._state.h[...] = checks.finite_array("h", value, (self._n_motors,))

    @property
    def A(self) -> np.ndarray:  # noqa: N802 (the paper's symbol)
        """(n, m) model matrix of the motor effect (copy)."""
        return self._state.A.copy()

    @A.setter
    def A(self, value: np.ndarray) -> None:  # noqa: N802 (the paper's symbol)
        self._state.A[...] = checks.finite_array("A", value, (self._n_sensors, self._n_motors))

    @property
    def b(self) -> np.ndarray:
        """(n,) model bias (copy)."""
        return self._state.b.copy()

    @b.setter
    def b(self, value: np.ndarray) -> None:
        self._state.b[...] = checks.finite_array("b", value, (self._n_sensors,))

    @property
    def S(self) -> np.ndarray:  # noqa: N802 (the paper's symbol)
        """(n, n) model matrix of the sensor self-effect (copy)."""
        return self._state.S.copy()

    @S.setter
    def S(self, value: np.ndarray) -> None:  # noqa: N802 (the paper's symbol)
        self._state.S[...] = checks.finite_array("S", value, (self._n_sensors, self._n_sensors))

    @property
    def Sigma(self) -> np.ndarray:  # noqa: N802 (the paper's symbol)
        """(n, n) running covariance of δx (copy)."""
        return self._state.Sigma.copy()

    @Sigma.setter
    def Sigma(self, value: np.ndarray) -> None:  # noqa: N802 (the paper's symbol)
        self._state.Sigma[...] = checks.finite_array(
            "Sigma", value, (self._n_sensors, self._n_sensors)
        )

    def state_dict(self) -> dict[str, Any]:
        """Full state, dimensions and parameters as plain values; resumes exactly when loaded.

        Unlike the reference implementation's ``restore()``, loading keeps the call counter, so
        the 20-call warm-up is not repeated.
        """
        saved: dict[str, Any] = {
            name: array.copy() for name, array in self._state._asdict().items()
        }
        saved["calls"] = self.calls
        saved["estimate_samples"] = self.estimate_samples
        saved["n_sensors"] = self._n_sensors
        saved["n_motors"] = self._n_motors
        saved["init_feedback_strength"] = self._init_feedback_strength
        saved.update(prefixed("params", self._params.as_dict()))
        return saved

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Resume from :meth:`state_dict` output (arrays or nested lists, e.g. from JSON).

        A state saved before the TiPI estimate kept its own samples (it has
        ``params.tipi_estimate_rate`` and no ``estimate_*`` fields) loads with the learning
        state exactly and an estimate without samples, whose buffers of ξ and L start as the
        learning rule's (the same values while learning was on).
        """
        dims = (state.get("n_sensors"), state.get("n_motors"))
        if dims != (self._n_sensors, self._n_motors):
            raise StateError(
                f"the state is for {dims[0]} sensors and {dims[1]} motors, this controller has "
                f"{self._n_sensors} and {self._n_motors}; build a TipiController of that size"
            )
        flat = initial_state(self._n_sensors, self._n_motors, 0.0)
        reference = state_views(flat, self._n_sensors, self._n_motors)._asdict()
        legacy = _LEGACY_PARAMETER in state
        missing = sorted(
            name
            for name in set(reference) - set(state)
            if not (legacy and name.startswith(_ESTIMATE_PREFIX))
        )
        if missing:
            raise StateError(f"the state lacks {missing}; pass a dict written by state_dict()")
        loaded = {
            name: np.array([_count(name, state[name])], dtype=np.float64)
            if name in _COUNTERS
            else checks.finite_array(name, state[name], value.shape)
            for name, value in reference.items()
            if name in state
        }
        saved_params = unprefixed("params", state)
        saved_params.pop(_LEGACY_PARAMETER.removeprefix("params."), None)
        params = TipiParams.from_dict(saved_params)
        self._init_feedback_strength = checks.real_in_range(
            "init_feedback_strength",
            state.get("init_feedback_strength", self._init_feedback_strength),
        )
        self.params = params
        for name, value in loaded.items():
            reference[name][...] = value
        if legacy and "estimate_samples" not in state:
            reference["estimate_error_buffer"][...] = reference["error_buffer"]
            reference["estimate_jacobian_buffer"][...] = reference["jacobian_buffer"]
        self._use(flat)


_COUNTERS = ("calls", "estimate_samples")
"""Saved fields that hold a count (an integer ≥ 0)."""
_ESTIMATE_PREFIX = "estimate_"
_LEGACY_PARAMETER = "params.tipi_estimate_rate"
"""The rate of the running means the TiPI estimate used before it kept its own samples."""


def _count(name: str, value: Any) -> int:
    try:
        return checks.integer_in_range(name, value, 0, 2**62)
    except ParameterError as error:
        raise StateError(f"invalid saved counter {name}: {error}") from error
