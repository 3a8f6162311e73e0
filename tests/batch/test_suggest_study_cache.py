"""experiments/suggest_study.py's cache: a study that varies only suggest-starts' settings reuses the baselines."""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType

from tests.conftest import ROOT


def _study_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("suggest_study", ROOT / "experiments" / "suggest_study.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve the module's annotations through sys.modules
    spec.loader.exec_module(module)
    return module


def test_baselines_are_keyed_by_the_settings_they_use() -> None:
    config = _study_module().Config
    base, other = config(pool=0.1, away_from_traces=False), config(pool=0.05, away_from_traces=True)
    assert base.key("laptop", 0, "own") == other.key("laptop", 0, "own")
    assert base.key("laptop", 0, "random") == other.key("laptop", 0, "random")  # one pick a round: the best
    assert base.key("laptop", 0, "weighted") != other.key("laptop", 0, "weighted")
    for asking in ({"bootstrap": True}, {"committee": "ee_position"}):  # what only the asking ensembles change
        changed = config(pool=0.1, away_from_traces=False, **asking)
        assert base.key("laptop", 0, "random") == changed.key("laptop", 0, "random")
        assert base.key("laptop", 0, "own") == changed.key("laptop", 0, "own")
        assert base.key("laptop", 0, "weighted") != changed.key("laptop", 0, "weighted")
    rounds_of_two = config(round=2, pool=0.1), config(round=2, pool=0.05)  # k = 2 spreads random's picks over the pool
    assert rounds_of_two[0].key("laptop", 0, "random") != rounds_of_two[1].key("laptop", 0, "random")
    assert base.key("laptop", 0, "own") != config(subspace="ee_xy").key("laptop", 0, "own")
    assert base.key("laptop", 0, "own") != base.key("laptop", 1, "own")
