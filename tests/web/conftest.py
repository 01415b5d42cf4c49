"""Fixtures the viewer tests share."""

from collections.abc import Iterator
from pathlib import Path

import pytest

from server.frames import FrameBus
from server.sessions import SessionManager
from server.settings import Settings
from server.storage import Storage


@pytest.fixture
def manager(tmp_path: Path) -> Iterator[SessionManager]:
    """A started session manager on a fresh data folder, closed after the test."""
    settings = Settings(data_dir=tmp_path)
    storage = Storage(settings.database_path)
    manager = SessionManager(storage, FrameBus(), settings)
    manager.start()
    yield manager
    manager.close()
    storage.close()
