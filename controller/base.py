"""What the controllers share: channel counts and a typed parameter set that can change live.

* :class:`HasParams`: a ``params`` property holding one :class:`~controller.params.Params`
  subclass. Parameter sets are frozen, so values change by assigning a new set, e.g.
  ``ctrl.params = ctrl.params.replace(eps_c=0.3)``; the assignment checks its type. The noise
  stage uses it on its own.
* :class:`ControllerBase`: ``HasParams`` plus the ``n_sensors`` and ``n_motors`` of the
  :class:`~controller.protocol.Controller` protocol, checked once at construction.

A subclass names its parameter type and, if it needs to, overrides ``_accept_params``::

    class Wave(ControllerBase[WaveParams]):
        _params_type = WaveParams

        def _accept_params(self, params: WaveParams) -> None:
            ...  # check params against n_motors, or derive values from it
"""

from __future__ import annotations

from typing import ClassVar, Generic, TypeVar

from controller import checks
from controller.errors import ParameterError
from controller.params import Params

ParamsT = TypeVar("ParamsT", bound=Params)


class HasParams(Generic[ParamsT]):
    """Holds a parameter set of type ``_params_type``, replaceable between steps.

    Subclasses set ``_params_type`` (and optionally ``_params_advice``, appended to the message
    for a parameter set of the wrong type) and call ``super().__init__(params)`` once whatever
    ``_accept_params`` reads is in place.
    """

    # Set at class level by each subclass; not a ClassVar only because a ClassVar cannot name
    # the type variable, and `type[ParamsT]` is what makes `_params_type()` a ``ParamsT``.
    _params_type: type[ParamsT]
    _params_advice: ClassVar[str] = ""

    def __init__(self, params: ParamsT | None = None) -> None:
        """Start with ``params``, or the parameter type's defaults if None."""
        self.params = self._params_type() if params is None else params

    @property
    def params(self) -> ParamsT:
        """The parameters; assign a new set of the same type to change them live."""
        return self._params

    @params.setter
    def params(self, params: ParamsT) -> None:
        if not isinstance(params, self._params_type):
            raise ParameterError(
                f"params must be a {self._params_type.__name__}, got {type(params).__name__}"
                f"{self._params_advice}"
            )
        self._accept_params(params)
        self._params = params

    def _accept_params(self, params: ParamsT) -> None:
        """Check ``params`` against this object, or derive values from it (subclasses override).

        Runs before ``params`` becomes current; raise :class:`ParameterError` to reject it, and
        nothing changes.
        """


class ControllerBase(HasParams[ParamsT]):
    """A controller's channel counts and parameters; subclasses add ``step`` and the rest.

    The counts are kept in ``_n_sensors`` and ``_n_motors`` for subclasses to read.
    """

    def __init__(self, n_sensors: int, n_motors: int, params: ParamsT | None = None) -> None:
        """Check the channel counts (ints ≥ 1), then take ``params`` (None: the defaults)."""
        self._n_sensors = checks.channel_count("n_sensors", n_sensors)
        self._n_motors = checks.channel_count("n_motors", n_motors)
        super().__init__(params)

    @property
    def n_sensors(self) -> int:
        """Number of sensor channels ``step`` expects."""
        return self._n_sensors

    @property
    def n_motors(self) -> int:
        """Number of motor channels ``step`` returns."""
        return self._n_motors
