"""Every scenario is importable, documented, and its YAML equals its
dataclass defaults (so the documented defaults cannot drift)."""

import pytest

from uavlab.config import load_config
from uavlab.runner import default_config_path, discover
from uavlab.scenario import Scenario

SCENARIOS = discover()


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_scenario_imports(name):
    scenario = SCENARIOS[name]
    assert isinstance(scenario, Scenario), f"{name}: {scenario!r}"
    assert scenario.description


@pytest.mark.parametrize("name", sorted(
    n for n, s in SCENARIOS.items() if isinstance(s, Scenario)))
def test_default_yaml_matches_dataclass(name):
    scenario = SCENARIOS[name]
    path = default_config_path(scenario)
    assert path.is_file(), f"missing {path}"
    assert load_config(scenario.config_type, path) == scenario.config_type()
    for top in ("duration", "seed"):
        assert hasattr(scenario.config_type(), top)
