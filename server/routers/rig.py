"""`/rig`: the lab rig's status, its link (connect, disconnect) and its e-stop.

Every call but `GET /rig` moves the rig or changes its state, so it needs the API token when one
is configured. `POST /rig/estop` is allowed in every state and returns at once.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Request

from server.dependencies import CHANGES, WITH_BODY, Authorised
from server.rig import RigManager, RigSnapshot
from server.schemas import ErrorMessage, RigConnect, RigEventPublic, RigPublic

router = APIRouter(prefix="/rig", tags=["rig"])


def get_rig(request: Request) -> RigManager:
    """The app's rig manager (created by the lifespan)."""
    return request.app.state.rig


Rig = Annotated[RigManager, Depends(get_rig)]

CONFLICT: dict[int | str, dict[str, Any]] = {
    409: {
        "model": ErrorMessage,
        "description": "the rig's state does not allow this (the message says what to do)",
    }
}


def rig_public(snapshot: RigSnapshot) -> RigPublic:
    """The rig as the API shows it."""
    status = snapshot.status
    events = [
        RigEventPublic(
            index=e.index,
            code=e.code,
            detail=e.detail,
            source=e.source,
            link_epoch=e.link_epoch,
            message=e.message,
        )
        for e in snapshot.events
    ]
    common: dict[str, Any] = {
        "connected": snapshot.connected,
        "estop_latched": snapshot.estop_latched,
        "session_id": snapshot.session_id,
        "session_fault": snapshot.session_fault,
        "events": events,
    }
    if status is None:
        return RigPublic(
            **common,
            state="disconnected",
            port=None,
            firmware_name=None,
            firmware_version=None,
            boot_id=None,
            n_chambers=0,
            armed=False,
            latched_reason=None,
            last_fault=None,
            sensors_stale=True,
            last_sample_age_s=None,
            pressure_kpa=None,
            accel_g=None,
            bend_adc=None,
            device_flags=[],
            samples_received=0,
            samples_lost=0,
            frames_bad=0,
            reconnects=0,
            device_resets=0,
            round_trip_s=None,
        )
    return RigPublic(
        **common,
        state=status.state.value,
        port=status.port,
        firmware_name=status.firmware_name,
        firmware_version=status.firmware_version,
        boot_id=status.boot_id,
        n_chambers=status.n_chambers,
        armed=status.armed,
        latched_reason=status.latched_reason,
        last_fault=status.last_fault,
        sensors_stale=status.sensors_stale,
        last_sample_age_s=status.last_sample_age_s,
        pressure_kpa=list(status.pressure_kpa) if status.pressure_kpa is not None else None,
        accel_g=list(status.accel_g) if status.accel_g is not None else None,
        bend_adc=list(status.bend_adc) if status.bend_adc is not None else None,
        device_flags=list(status.device_flags),
        samples_received=status.samples_received,
        samples_lost=status.samples_lost,
        frames_bad=status.frames_bad,
        reconnects=status.reconnects,
        device_resets=status.device_resets,
        round_trip_s=status.round_trip_s,
    )


@router.get("")
def get_rig_status(rig: Rig) -> RigPublic:
    """Link state, firmware, latest pressures and readings, faults, the session driving it."""
    return rig_public(rig.snapshot())


@router.post("/connect", dependencies=Authorised, responses={**CHANGES, **WITH_BODY, **CONFLICT})
def connect_rig(rig: Rig, request: Annotated[RigConnect | None, Body()] = None) -> RigPublic:
    """Open the rig's port and handshake (a few seconds at most); the rig stays vented."""
    return rig_public(rig.connect((request or RigConnect()).port))


@router.post("/disconnect", dependencies=Authorised, responses={**CHANGES, **CONFLICT})
def disconnect_rig(rig: Rig) -> RigPublic:
    """Vent every chamber and close the link; refused while a session drives the rig."""
    return rig_public(rig.disconnect())


@router.post("/estop", dependencies=Authorised, responses=CHANGES)
def estop_rig(rig: Rig) -> RigPublic:
    """Soft e-stop, in any state: vent all, pump off, fail the session driving the rig, latch
    until `POST /rig/estop/clear`."""
    return rig_public(rig.estop())


@router.post("/estop/clear", dependencies=Authorised, responses={**CHANGES, **CONFLICT})
def clear_rig_estop(rig: Rig) -> RigPublic:
    """Clear a latched e-stop once the rig was checked; it stays vented until a session runs."""
    return rig_public(rig.clear_estop())
