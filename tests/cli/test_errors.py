"""How the CLI words library errors: parameters as flags, values as typed, markup never interpreted."""

from __future__ import annotations

from pathlib import Path

from ferlctl.cli.app import message
from ferlctl.errors import FeatureError, UsageError
from tests.conftest import assert_user_error, run_cli


def test_parameters_become_flags_and_values_read_as_typed() -> None:
    err = UsageError("a trace may be named once", parameter="trace_ids", value=[0, 0])
    assert str(err) == "trace_ids=[0, 0]: a trace may be named once"
    assert message(err) == "--trace-ids 0,0: a trace may be named once"
    renamed = UsageError("simulate at least one trace", parameter="count", value=0)
    assert message(renamed) == "-n 0: simulate at least one trace"
    mention = FeatureError("needs two traces; name the `subspace`")
    assert message(mention) == "needs two traces; name the --subspace"


def test_library_option_errors_reach_the_user_as_flags(tmp_path: Path) -> None:
    missing = tmp_path / "s.parquet"
    assert_user_error(
        run_cli("learn-feature", missing, "--seeds", "5-2", "-o", tmp_path / "f"), 2, "--seeds 5-2", "backwards"
    )
    assert_user_error(
        run_cli("learn-feature", missing, "--seeds", "99999999999999999999", "-o", tmp_path / "f"), 2, "--seeds"
    )
    assert_user_error(
        run_cli("learn-feature", missing, "--trace-ids", "a,b", "-o", tmp_path / "f"), 2, "--trace-ids a,b"
    )
    assert not (tmp_path / "f").exists()


def test_user_text_is_never_read_as_markup(tmp_path: Path) -> None:
    odd = tmp_path / "[bold]x[@name='pr2'].bag"
    odd.write_bytes(b"not a bag")
    result = run_cli("ingest", odd, "-o", tmp_path / "t.parquet")
    assert_user_error(result, 1, "[bold]x[@name='pr2'].bag")
