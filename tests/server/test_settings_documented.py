"""Every setting of `server/settings.py` is documented: docs/api.md's settings table names each
`VOXPLORE_*` variable (the rig's are detailed in docs/rig.md)."""

from __future__ import annotations

from pathlib import Path

from server.settings import Settings

DOCS = Path(__file__).resolve().parents[2] / "docs"


def variable(field: str) -> str:
    return f"`VOXPLORE_{field.upper()}`"


def test_the_settings_table_names_every_setting() -> None:
    table = (DOCS / "api.md").read_text().split("## Settings", 1)[1].split("\n## ", 1)[0]
    missing = [variable(name) for name in Settings.model_fields if variable(name) not in table]
    assert not missing, f"docs/api.md's settings table lacks {missing}"


def test_the_rig_settings_are_detailed_in_the_rig_guide() -> None:
    rig = (DOCS / "rig.md").read_text()
    missing = [
        f"VOXPLORE_{name.upper()}"
        for name in Settings.model_fields
        if name.startswith("rig_") and f"VOXPLORE_{name.upper()}" not in rig
    ]
    assert not missing, f"docs/rig.md lacks {missing}"
