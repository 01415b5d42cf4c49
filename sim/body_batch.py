"""Many simulated bodies stepped together: one `sim.batch.Batch` call per control step.

    bodies = [SimBody("inchworm") for _ in range(64)]
    for body, seed in zip(bodies, range(64)):
        body.reset(seed)
    batch = BodyBatch(bodies)
    results = batch.step(motors)            # [(sensors, info)] per body, as body.step gives

Each body's step is `SimBody.step`'s, planned and finished by the body itself
(`SimBody.plan_step` / `finish_step`), with the interval advanced by the batch: the same
sensors, info and state, bit for bit, as stepping each body alone, without the pose frames
(`info` has no `frame_*` entries; taking frames changes no result). Resets stay per body
(`SimBody.reset`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from sim.batch import Batch, BatchDiverged
from sim.body import SimBody
from sim.errors import SimInputError


class BodyBatch:
    """`SimBody`s of one time step stepped by one batch call (see the module's docstring).

    Args:
        bodies: the bodies (any robots whose models share `dt_s`).
        parallel: run the bodies on all numba threads, one body per task.
        should_stop: asked between the chunks of substeps of every step (`SimulationStopped`).
    """

    def __init__(
        self,
        bodies: Sequence[SimBody],
        parallel: bool = True,
        should_stop: Callable[[], bool] | None = None,
    ) -> None:
        self.bodies = tuple(bodies)
        self.parallel = parallel
        self.should_stop = should_stop
        self._batch = Batch([body.model for body in self.bodies])

    def step(
        self, motors: Sequence[np.ndarray], which: Sequence[int] | None = None
    ) -> list[tuple[np.ndarray, dict[str, Any]]]:
        """One control step of the bodies `which` (default all), body `which[i]` driven by
        `motors[i]`; each body's (sensors, info) as its `SimBody.step` returns them.

        Raises:
            SimInputError: bad motors (the message names the body), or bodies whose control
                interval or sample rate differ.
            BatchDiverged: some bodies diverged (named by their index in `bodies`); the others
                completed their step.
        """
        chosen = list(range(len(self.bodies))) if which is None else [int(i) for i in which]
        if len(motors) != len(chosen):
            raise SimInputError(f"{len(chosen)} bodies to step need as many motor vectors")
        plans = []
        for body, body_motors in zip(chosen, motors, strict=True):
            try:
                plans.append(self.bodies[body].plan_step(body_motors))
            except SimInputError as error:
                raise SimInputError(f"body {body}: {error}") from None
        timing = {(plan.duration_s, plan.sample_interval_s) for plan in plans}
        if len(timing) > 1:
            raise SimInputError(
                "bodies stepped together need one control interval and one sample rate, got "
                f"(interval s, sample period s) {sorted(timing)}"
            )
        batch = self._batch if which is None else self._batch.select(chosen)
        duration_s, sample_interval_s = timing.pop()
        try:
            samples = batch.advance(
                [plan.state for plan in plans],
                [plan.control for plan in plans],
                duration_s,
                sample_interval_s,
                self.parallel,
                self.should_stop,
            )
        except BatchDiverged as error:
            for position, plan in enumerate(plans):
                if position not in error.bodies:
                    self.bodies[chosen[position]].finish_step(plan, error.samples[position])
            named = {chosen[position]: cause for position, cause in error.bodies.items()}
            raise BatchDiverged(named, error.samples) from None
        return [
            self.bodies[body].finish_step(plan, body_samples)
            for body, plan, body_samples in zip(chosen, plans, samples, strict=True)
        ]
