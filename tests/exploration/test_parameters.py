"""One parameter set: the service, the viewer and the command line read the same defaults."""

from __future__ import annotations

import argparse

import pytest

from experiment.explore import ExploreSettings
from exploration.parameters import LIVE_FIELDS, START_ONLY, ExplorationParameters
from server.cli import build_parser
from server.schemas import ParametersUpdate, SessionCreate
from web.dashboard import ADVANCED_SLIDERS, SLIDERS

DEFAULTS = ExplorationParameters().model_dump()


def subcommand(name: str) -> argparse.ArgumentParser:
    commands = next(
        action
        for action in build_parser()._actions
        if isinstance(action, argparse._SubParsersAction)
    )
    return commands.choices[name]


def test_a_new_session_gets_the_defaults_field_by_field() -> None:
    assert SessionCreate().parameters.model_dump() == DEFAULTS
    assert SessionCreate.model_validate({"robot": "legged"}).parameters.model_dump() == DEFAULTS


def test_the_batch_pipelines_settings_have_the_same_defaults_field_by_field() -> None:
    settings = ExploreSettings()
    assert settings.parameters.model_dump() == DEFAULTS
    assert {name: getattr(settings, name) for name in DEFAULTS} == DEFAULTS


@pytest.mark.parametrize("command", ["explore", "reproduce"])
def test_every_command_line_option_defaults_to_the_parameter_set(command: str) -> None:
    parser = subcommand(command)
    options = {a.dest: a.default for a in parser._actions if a.dest in DEFAULTS}
    assert len(options) >= 15
    for name, default in options.items():
        assert default == DEFAULTS[name], name
        assert type(default) is type(DEFAULTS[name]), name


def outside_values(name: str) -> list[object]:
    """Values just outside a parameter's bounds (none for unbounded ones)."""
    info = ExplorationParameters.model_fields[name]
    step = 1 if info.annotation is int else 1e-6
    values: list[object] = []
    for bound in info.metadata:
        for low in ("ge", "gt"):
            if getattr(bound, low, None) is not None:
                values.append(getattr(bound, low) - (step if low == "ge" else 0))
        for high in ("le", "lt"):
            if getattr(bound, high, None) is not None:
                values.append(getattr(bound, high) + (step if high == "le" else 0))
    return values


def test_the_update_schema_has_every_live_parameter_and_no_start_only_one() -> None:
    assert set(ParametersUpdate.model_fields) == set(LIVE_FIELDS)
    assert set(LIVE_FIELDS) | set(START_ONLY) == set(DEFAULTS)


@pytest.mark.parametrize("name", LIVE_FIELDS)
def test_a_value_refused_at_creation_is_refused_by_an_update(name: str) -> None:
    for value in outside_values(name):
        with pytest.raises(ValueError):
            ExplorationParameters.model_validate({name: value})
        with pytest.raises(ValueError):
            ParametersUpdate.model_validate({name: value})
    assert ParametersUpdate.model_validate({name: DEFAULTS[name]}).changes() == {
        name: DEFAULTS[name]
    }


def test_the_viewers_sliders_set_parameters_within_their_bounds() -> None:
    for slider in (*SLIDERS, *ADVANCED_SLIDERS):
        assert slider.field in LIVE_FIELDS
        for value in (slider.low, slider.high):
            ExplorationParameters.model_validate({slider.field: value})
        assert slider.low <= DEFAULTS[slider.field] <= slider.high
