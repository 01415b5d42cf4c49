"""`/sessions/{id}/controller`: TiPI's matrices C, A, h and b after any recorded step."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from server.dependencies import Manager, errors
from server.errors import InvalidInput
from server.schemas import ControllerStepPublic, ControllerStepsPublic

router = APIRouter(prefix="/sessions", tags=["sessions"])

MAX_CONTROLLER_STEPS = 1000
"""Steps one request may ask for (a range): 1000 steps of the inchworm are about 0.4 MB."""

Step = Annotated[int | None, Query(ge=1, le=2**62, description="one step (1-based)")]
First = Annotated[int | None, Query(ge=1, le=2**62, description="first step of a range")]
Last = Annotated[int | None, Query(ge=1, le=2**62, description="last step of a range")]


@router.get("/{session_id}/controller", responses=errors(404))
def controller_steps(
    session_id: str,
    manager: Manager,
    step: Step = None,
    first: First = None,
    last: Last = None,
) -> ControllerStepsPublic:
    """TiPI's C, A, h and b after `step`, or after each of the steps `first`…`last`
    (inclusive, at most 1000; only `first`: the 1000 from it on, only `last`: the 1000 up to it),
    or, with neither, after the last recorded step. A session
    without TiPI (sine, babbling, a pattern replay) has none: 404."""
    if step is not None and (first is not None or last is not None):
        raise InvalidInput("give either step or first/last, not both", ("query", "step"))
    if step is not None:
        first = last = step
    elif first is not None and last is None:  # an open range: bounded from its given end
        last = first + MAX_CONTROLLER_STEPS - 1
    elif last is not None and first is None:
        first = max(1, last - MAX_CONTROLLER_STEPS + 1)
    if first is not None and last is not None:
        if first > last:
            raise InvalidInput(f"first ({first}) is after last ({last})", ("query", "first"))
        if last - first + 1 > MAX_CONTROLLER_STEPS:
            raise InvalidInput(
                f"ask for at most {MAX_CONTROLLER_STEPS} steps at a time "
                f"(first={first}, last={last})",
                ("query", "last"),
            )
    record = manager.get(session_id)
    found = manager.controller_steps(session_id, first, last)
    stored = manager.controller_step_range(session_id) or (0, 0)
    return ControllerStepsPublic(
        session_id=session_id,
        sensor_names=[str(row[0]) for row in record.sensor_channels],
        motor_names=[str(row[0]) for row in record.motor_channels],
        first_step=stored[0],
        last_step=stored[1],
        data=[
            ControllerStepPublic(
                step=number,
                C=matrices.C.tolist(),
                A=matrices.A.tolist(),
                h=matrices.h.tolist(),
                b=matrices.b.tolist(),
                c_norm=matrices.c_norm,
                a_norm=matrices.a_norm,
            )
            for number, matrices in found
        ],
        count=len(found),
    )
