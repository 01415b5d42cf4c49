"""The live stream's fan-out: each session's newest frame to every websocket client watching it.

One `StreamHub` per app, made on the server's event loop (the lifespan makes it):

    hub = StreamHub(bus, is_live)                 # is_live(session_id): blocking, in a thread
    async with hub.watch(session_id) as watch:    # one watch per websocket client
        while (frame := await watch.next()) is not None:
            await websocket.send_text(frame.json_text(voxels))   # encoded once per frame

What a client costs, and what it does not:

* the bus calls the hub once per published frame of a watched session, on the worker's thread,
  and the hub only schedules a call on the loop (`call_soon_threadsafe`: never blocks);
* on the loop, the session's newest frame is offered to each of its watches: a watch holds one
  frame, the newest not yet taken, so a client whose send is still in flight skips frames
  (latest wins) and nothing queues, whatever the number or speed of the clients;
* a client waiting for a frame awaits an `asyncio.Event`: no polling, no CPU;
* one task per watched session, not per client, checks the session's state every `check_s`
  and ends its watches (after their last frame) once the session is no longer live.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field

from fastapi.concurrency import run_in_threadpool

from server.frames import Frame, FrameBus

STATE_CHECK_S = 0.5
"""How often a watched session's state is read (s): a stream closes this long after its end."""

logger = logging.getLogger(__name__)


class Watch:
    """One client's view of a session's frames: the newest one it has not taken yet."""

    def __init__(self, frame: Frame | None) -> None:
        self._frame = frame
        self._offered = frame
        self._ended = False
        self._ready = asyncio.Event()
        if frame is not None:
            self._ready.set()

    def offer(self, frame: Frame) -> None:
        """Make `frame` the one `next` returns (replacing one not taken yet)."""
        if frame is self._offered or self._ended:
            return
        self._frame = self._offered = frame
        self._ready.set()

    def end(self) -> None:
        """No more frames: `next` returns the one not taken yet, if any, then None."""
        self._ended = True
        self._ready.set()

    def cancel(self) -> None:
        """The client left: `next` returns None at once."""
        self._frame = None
        self.end()

    async def next(self) -> Frame | None:
        """The newest frame not taken yet, waiting for one; None once the watch has ended."""
        while True:
            frame, self._frame = self._frame, None
            if frame is not None:
                return frame
            if self._ended:
                return None
            self._ready.clear()
            await self._ready.wait()


@dataclass
class _Channel:
    """The watches of one session and the task that follows its state."""

    watches: set[Watch] = field(default_factory=set)
    follower: asyncio.Task[None] | None = None


class StreamHub:
    """Hands each watched session's newest frame to its watches (see the module's docstring).

    Make it on the event loop that serves the websockets; `close()` ends every watch."""

    def __init__(
        self, bus: FrameBus, is_live: Callable[[str], bool], check_s: float = STATE_CHECK_S
    ) -> None:
        self._loop = asyncio.get_running_loop()
        self._bus = bus
        self._is_live = is_live
        self._check_s = check_s
        self._channels: dict[str, _Channel] = {}
        self._watched: frozenset[str] = frozenset()  # read by the publishing threads
        self._stop_listening = bus.listen(self._published)

    @property
    def watch_count(self) -> int:
        """How many watches are open, over every session."""
        return sum(len(channel.watches) for channel in self._channels.values())

    @contextlib.asynccontextmanager
    async def watch(self, session_id: str) -> AsyncIterator[Watch]:
        """A watch of `session_id`'s frames, starting with the newest one on the bus."""
        channel = self._channels.get(session_id)
        if channel is None:
            channel = self._channels[session_id] = _Channel()
            self._watched = frozenset(self._channels)
            channel.follower = self._loop.create_task(self._follow(session_id, channel))
        watch = Watch(self._bus.latest(session_id))  # after `_watched`: no frame is missed
        channel.watches.add(watch)
        try:
            yield watch
        finally:
            channel.watches.discard(watch)
            if not channel.watches:
                self._drop(session_id, channel)

    def close(self) -> None:
        """Stop listening to the bus and end every watch."""
        self._stop_listening()
        for session_id, channel in list(self._channels.items()):
            for watch in channel.watches:
                watch.end()
            self._drop(session_id, channel)

    # --- the bus's side (publishing threads) ------------------------------------------------

    def _published(self, frame: Frame) -> None:
        if frame.session_id in self._watched:
            with contextlib.suppress(RuntimeError):  # the loop has closed: nobody watches
                self._loop.call_soon_threadsafe(self._deliver, frame.session_id)

    # --- the loop's side ---------------------------------------------------------------------

    def _deliver(self, session_id: str) -> None:
        channel = self._channels.get(session_id)
        frame = self._bus.latest(session_id)  # the newest, whichever publish scheduled this
        if channel is None or frame is None:
            return
        for watch in channel.watches:
            watch.offer(frame)

    async def _follow(self, session_id: str, channel: _Channel) -> None:
        """End the session's watches once it is no longer live."""
        live = True
        while live:
            await asyncio.sleep(self._check_s)
            try:
                live = await run_in_threadpool(self._is_live, session_id)
            except Exception:  # storage closed at shutdown, the session deleted, ...
                logger.debug("the state of session %s is unreadable", session_id, exc_info=True)
                live = False
        self._deliver(session_id)  # its last frame came before its end: offer it first
        for watch in channel.watches:
            watch.end()
        self._drop(session_id, channel, cancel=False)

    def _drop(self, session_id: str, channel: _Channel, cancel: bool = True) -> None:
        if self._channels.get(session_id) is channel:
            del self._channels[session_id]
            self._watched = frozenset(self._channels)
        if cancel and channel.follower is not None:
            channel.follower.cancel()
