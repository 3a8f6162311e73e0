"""A file never makes ferlctl import code: ``module:function`` ground truths come only from what a person types."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from ferlctl.artefacts import provenance
from ferlctl.errors import ArtefactError, UsageError
from ferlctl.groundtruth import resolve
from ferlctl.reward.terms import make_term, read_reward
from tests.conftest import assert_user_error, run_cli

#: Imported only if ferlctl wrongly imports what a file names: importing it prints the Zen of Python.
PROBE = "this:s"


def test_a_name_no_one_typed_is_not_imported() -> None:
    sys.modules.pop("this", None)
    with pytest.raises(UsageError, match="names code to import"):
        resolve(PROBE)
    assert "this" not in sys.modules


def test_a_reward_term_never_names_code() -> None:
    with pytest.raises(UsageError, match="names code to import, and a reward never does"):
        make_term("os:getcwd", 1.0)


def test_a_reward_file_naming_code_is_refused_without_importing_it(tmp_path: Path) -> None:
    reward = tmp_path / "REWARD.json"
    document = {
        "schema": "ferlctl.reward",
        "schema_version": 1,
        "terms": [{"name": "zen", "kind": "ground_truth", "weight": 1.0, "range": 1.0, "feature": PROBE}],
        "provenance": provenance("reward", [], {}),
    }
    reward.write_text(json.dumps(document))
    with pytest.raises(ArtefactError, match="names code to import"):
        read_reward(reward)
    result = run_cli("reward", "show", reward)
    assert_user_error(result, result.code or 1, "names code to import")
    assert "Beautiful is better than ugly" not in result.stdout + result.stderr


def test_reward_init_refuses_code_before_writing(tmp_path: Path) -> None:
    result = run_cli("reward", "init", "--term", "builtins:print=1", "-o", tmp_path / "REWARD.json")
    assert_user_error(result, 2, "names code to import")
    assert not (tmp_path / "REWARD.json").exists()
