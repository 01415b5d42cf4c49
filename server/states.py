"""The states of a session and the one table of the transitions a caller may ask for.

created ─start→ queued ⇄ running ⇄ paused      (queued: waiting for a free running slot)
running → finished | diverged | failed        (the worker ends it)
any live state ─stop→ stopped;  server down → interrupted ─resume→ queued / running
"""

from __future__ import annotations

from enum import StrEnum


class SessionState(StrEnum):
    """Where a session is in its life (stored and shown as its value)."""

    CREATED = "created"
    QUEUED = "queued"
    RUNNING = "running"
    PAUSED = "paused"
    FINISHED = "finished"
    STOPPED = "stopped"
    DIVERGED = "diverged"
    FAILED = "failed"
    INTERRUPTED = "interrupted"


LIVE = frozenset({SessionState.QUEUED, SessionState.RUNNING, SessionState.PAUSED})
"""States with a worker thread."""

TERMINAL = frozenset(
    {SessionState.FINISHED, SessionState.STOPPED, SessionState.DIVERGED, SessionState.FAILED}
)
"""States a session never leaves."""


class Action(StrEnum):
    """A transition a caller (REST, the viewer) asks for."""

    START = "start"
    PAUSE = "pause"
    RESUME = "resume"
    STOP = "stop"


ALLOWED_FROM: dict[Action, tuple[frozenset[SessionState], str]] = {
    Action.START: (frozenset({SessionState.CREATED}), "only a created session can be started"),
    Action.PAUSE: (
        frozenset({SessionState.RUNNING, SessionState.QUEUED}),
        "only a running or queued session can be paused",
    ),
    Action.RESUME: (
        frozenset({SessionState.PAUSED, SessionState.INTERRUPTED}),
        "only a paused or interrupted session can be resumed",
    ),
    Action.STOP: (
        frozenset({SessionState.CREATED, SessionState.INTERRUPTED, *LIVE}),
        "only a session not yet ended can be stopped",
    ),
}
"""For each action: the states it may start from, and what to say when it may not."""

NEXT_STEP_HINT: dict[SessionState, str] = {
    SessionState.CREATED: "start it with POST /sessions/{id}/start",
    SessionState.PAUSED: "resume it with POST /sessions/{id}/resume",
    SessionState.INTERRUPTED: "resume it with POST /sessions/{id}/resume",
    SessionState.RUNNING: "pause or stop it with POST /sessions/{id}/pause or /stop",
    SessionState.QUEUED: "it will run when a slot frees",
}
"""What a caller can do with a session in each state (ended ones: the default below)."""

ENDED_HINT = "it has ended: create a new session or replay a pattern"


def hint(state: SessionState, session_id: str) -> str:
    """What to do next with a session in `state`."""
    return NEXT_STEP_HINT.get(state, ENDED_HINT).replace("{id}", session_id)


def interrupted_message(backend: str) -> str:
    """What an interrupted session's message says to do: resume, or (on the rig) start anew."""
    if backend == "rig":
        return (
            "the server stopped while this rig session was live; its steps are kept, and a rig "
            "session cannot resume (the rig's state is gone): create a new one"
        )
    return (
        "the server stopped while this session was live; POST /sessions/{id}/resume continues "
        "from its last recorded step"
    )
