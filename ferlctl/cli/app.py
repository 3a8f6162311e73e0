"""The ferlctl command line: the typer app, its stage modules, and where a FerlError becomes one line.

Each stage module holds plain functions (one per command) and never imports this module; the app
registers them here. Heavy imports happen inside the commands, so ``ferlctl --help`` stays fast.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable
from typing import Annotated, NoReturn

import typer
from typer.core import TyperArgument, TyperCommand

from ferlctl import __version__
from ferlctl.cli import corrections, evaluate, features, ingest, irl, reward, simulate, states, suggest, teach
from ferlctl.cli.options import flag, render_message, render_value
from ferlctl.errors import FerlError

app = typer.Typer(
    name="ferlctl",
    help="Feature Expansive Reward Learning from recorded robot sessions: recordings -> traces -> "
    "raw states -> learned features -> evaluation reports.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
)


class Command(TyperCommand):
    """Help as git and mcap print it: ``INPUT...`` in the usage line, no type tags on arguments."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        for param in self.params:
            if isinstance(param, TyperArgument):
                setattr(param, "display_type_rich", lambda ctx: None)  # noqa: B010 - shadow the method per instance

    def get_short_help_str(self, limit: int = 45) -> str:
        """The whole first sentence in command listings (click cuts it at 45 characters)."""
        return super().get_short_help_str(limit=max(limit, 100))

    def collect_usage_pieces(self, ctx: typer.Context) -> list[str]:  # type: ignore[override]
        """``[OPTIONS]``, then each argument by its metavar; repeated ones end in ``...``."""
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if isinstance(param, TyperArgument):
                name = param.display_name_raw + ("..." if param.nargs != 1 else "")
                pieces.append(name if param.required else f"[{name}]")
        return pieces


kinematics_app = typer.Typer(help="Check robot models against recorded frames.", no_args_is_help=True)
simulate_app = typer.Typer(help="Simulated teachers for robot-free runs.", no_args_is_help=True)
reward_app = typer.Typer(help="Rewards: weighted sums of features.", no_args_is_help=True)

#: Every command, in the order the help lists them: (group, name, function).
COMMANDS: list[tuple[typer.Typer, str, Callable[..., None]]] = [
    (app, "ingest", ingest.ingest),
    (app, "states", states.states),
    (kinematics_app, "check", states.kinematics_check),
    (app, "select-subspace", features.select_subspace),
    (app, "learn-feature", features.learn_feature),
    (app, "rate", features.rate),
    (app, "show", features.show),
    (app, "apply", features.apply),
    (app, "suggest-starts", suggest.suggest_starts),
    (app, "testset", evaluate.testset),
    (app, "evaluate", evaluate.evaluate),
    (simulate_app, "traces", simulate.simulate_traces),
    (simulate_app, "corrections", simulate.simulate_corrections),
    (simulate_app, "demos", simulate.simulate_demos),
    (reward_app, "init", reward.reward_init),
    (reward_app, "show", reward.reward_show),
    (app, "pairs", reward.pairs),
    (app, "plan", reward.plan),
    (app, "correct", corrections.correct),
    (app, "irl", irl.irl),
    (app, "learn-reward", irl.learn_reward),
    (app, "evaluate-reward", irl.evaluate_reward),
    (app, "teach", teach.teach),
]
for group, name, function in COMMANDS:
    group.command(name, cls=Command)(function)
app.add_typer(kinematics_app, name="kinematics")
app.add_typer(simulate_app, name="simulate")
app.add_typer(reward_app, name="reward")


def _version(value: bool) -> None:
    if value:
        print(f"ferlctl {__version__}")
        raise typer.Exit


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """ferlctl: FERL (Bobu et al., HRI 2021) as a command-line pipeline."""


def message(err: FerlError) -> str:
    """A library error in the CLI's words: parameters spelled as the flags that set them."""
    text = render_message(err.message)
    if err.parameter is None:
        return text
    return f"{flag(err.parameter)} {render_value(err.value)}: {text}"


class Terminated(KeyboardInterrupt):
    """SIGTERM: the run ends as on Ctrl-C (temporary files removed on the way out), with the shell's 143."""


def _terminate(signum: int, _frame: object) -> None:
    raise Terminated


def main() -> None:
    """Console entry point: user errors become one line on stderr and a non-zero exit code."""
    from ferlctl.cli import display
    from ferlctl.runtime import keep_freed_memory

    keep_freed_memory()
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN:  # an ignored signal (nohup, a batch) stays so
        signal.signal(signal.SIGTERM, _terminate)
    try:
        app()  # standalone: usage errors exit 2 with click's message
    except SystemExit as done:
        stop = _interruption(done)  # typer turns a signal inside a command into a silent exit 130
        if stop is not None:
            _stopped(stop)
        if done.code in (0, None):
            display.flush_success_notes()
        raise
    except FerlError as err:
        display.error(message(err))
        sys.exit(err.exit_code)
    except OSError as err:  # a path the system refuses (a 256-character name): one line like any other error
        display.error(f"{err.filename}: {err.strerror or err}" if err.filename else f"{err.strerror or err}")
        sys.exit(1)
    except KeyboardInterrupt as stop:
        _stopped(stop)


def _interruption(err: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C or SIGTERM an exit was raised for (found along its causes), if any."""
    seen: BaseException | None = err
    while seen is not None and not isinstance(seen, KeyboardInterrupt):
        seen = seen.__cause__ or seen.__context__
    return seen


def _stopped(stop: KeyboardInterrupt) -> NoReturn:
    """End a run a signal stopped, as the shell expects: one line, 143 for SIGTERM, 130 for Ctrl-C."""
    from ferlctl.cli import display

    terminated = isinstance(stop, Terminated)
    display.error(f"{'terminated' if terminated else 'interrupted'}; nothing was written")
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed or broken pipe has nothing left to take
            stream.flush()
    # Not sys.exit: when the signal lands inside an exec() of source text (dataclasses and rosbags' type store
    # generate code that way), CPython 3.11 remembers the interrupt as unhandled and, at the end of
    # finalisation, kills the process with SIGINT instead of exiting with this status (seen in CI). Everything
    # that had to be undone was undone while the interrupt unwound the command.
    os._exit(128 + (signal.SIGTERM if terminated else signal.SIGINT))
