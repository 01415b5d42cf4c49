"""`/sweeps`: start a sweep (explorations over a grid, `docs/sweeps.md`), follow it, stop it."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request, status
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, Field

from server.dependencies import CHANGES, WITH_BODY, Authorised, errors
from server.sweeps import SweepManager

router = APIRouter(prefix="/sweeps", tags=["sweeps"])


def get_sweeps(request: Request) -> SweepManager:
    """The app's sweep manager (made by the lifespan)."""
    return request.app.state.sweeps


Sweeps = Annotated[SweepManager, Depends(get_sweeps)]


class SweepCreate(BaseModel):
    """A new sweep."""

    model_config = ConfigDict(extra="forbid", strict=True)

    spec: str = Field(
        min_length=1,
        max_length=100_000,
        description="the sweep's TOML text, as `voxplore sweep` reads it (docs/sweeps.md)",
    )


class SweepPublic(BaseModel):
    """A sweep: its state (starting, running, finished, stopped, interrupted), progress
    (`progress.json`: total, done, diverged, failed, running, pending, eta_s) and, from
    `GET /sweeps/{id}`, its table's rows (`cells`)."""

    id: str
    name: str
    state: str
    progress: dict[str, Any]
    cells: list[dict[str, Any]] | None = None


class SweepsPublic(BaseModel):
    """Sweeps, newest first (without their cells)."""

    data: list[SweepPublic]
    count: int


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    dependencies=Authorised,
    responses={**CHANGES, **WITH_BODY},
)
async def create_sweep(request: SweepCreate, sweeps: Sweeps) -> SweepPublic:
    """Validate a sweep spec and start it in a child process (422 says what is wrong)."""
    record = await run_in_threadpool(sweeps.create, request.spec)
    return SweepPublic(**sweeps.status(record.id))


@router.get("")
def list_sweeps(sweeps: Sweeps) -> SweepsPublic:
    """Every sweep of the data folder with its progress."""
    data = [SweepPublic(**sweeps.status(i, with_cells=False)) for i in sweeps.list_ids()]
    return SweepsPublic(data=data, count=len(data))


@router.get("/{sweep_id}", responses=errors(404))
def get_sweep(sweep_id: str, sweeps: Sweeps) -> SweepPublic:
    """One sweep: its progress and its table, one row per cell that has ended."""
    return SweepPublic(**sweeps.status(sweep_id))


@router.post("/{sweep_id}/stop", dependencies=Authorised, responses={**CHANGES, **errors(404, 409)})
def stop_sweep(sweep_id: str, sweeps: Sweeps) -> SweepPublic:
    """End a running sweep after its cells in flight (re-running its spec resumes it)."""
    return SweepPublic(**sweeps.stop(sweep_id))
