"""Everything the CLI shows: the two consoles, the progress bar, tables and notes.

Consoles never interpret markup: paths, topic names and parser messages come from users' files, and
``[@name='pr2']`` must print as written.
"""

from __future__ import annotations

import itertools
import sys
from contextlib import contextmanager
from typing import TYPE_CHECKING

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn
from rich.table import Table
from rich.text import Text

from ferlctl.errors import FerlError

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator, Sequence


class _Results(Console):
    """The results console (stdout): a write the system refuses (``> /dev/full``, a reader that went away) or
    a closed stdout (``>&-``) is one error naming standard output, never a traceback or a silent loss."""

    def _check_buffer(self) -> None:
        if sys.stdout is None and self._buffer and self._buffer_index == 0:
            del self._buffer[:]
            raise FerlError("standard output is closed: the results have nowhere to go")
        try:
            super()._check_buffer()
        except OSError as err:
            del self._buffer[:]
            msg = f"cannot write to standard output ({err.strerror or err})"
            raise FerlError(msg) from None


#: Messages, notes and progress (stderr), and results (stdout).
console = Console(stderr=True, markup=False, highlight=False)
out = _Results(markup=False, highlight=False)


class ProgressBar:
    """The library's progress protocol drawn as a rich bar (silent when stderr is not a terminal)."""

    def __init__(self, bar: Progress, description: str) -> None:
        self._bar, self._description = bar, description
        self._task: TaskID = bar.add_task(description, total=None)

    def start(self, label: str, total: int) -> None:
        """A new phase: reset the bar to ``total``."""
        self._bar.reset(self._task, total=total, description=f"{self._description} {label}".strip())

    def advance(self, count: int = 1) -> None:
        """Advance the current phase."""
        self._bar.advance(self._task, count)


@contextmanager
def progress_bar(description: str) -> Iterator[ProgressBar]:
    """A transient bar for one stage."""
    with Progress(
        TextColumn("{task.description}", style="bold", markup=False),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
        disable=not console.is_terminal,
    ) as bar:
        yield ProgressBar(bar, description)


#: Rows a result table shows; the rest are counted in its caption (a recording of 10^5 tiny traces would
#: otherwise spend minutes laying out a table nobody reads; every row is in the artefact).
MAX_ROWS = 50


def table(title: str, columns: Sequence[str], rows: Iterable[Sequence[str]], *, right: Sequence[str] = ()) -> None:
    """Print a result table on stdout, its first :data:`MAX_ROWS` rows and a count of the others."""
    result = Table(title=title)
    for column in columns:
        result.add_column(column, justify="right" if column in right else "left")
    rows = iter(rows)
    for row in itertools.islice(rows, MAX_ROWS):
        result.add_row(*row)
    hidden = sum(1 for _ in rows)
    if hidden:
        result.caption = f"... and {hidden:,} more row(s), not shown"
    out.print(result)


def facts(title: str, rows: Iterable[tuple[str, str]]) -> None:
    """Print a two-column key/value table on stdout."""
    result = Table(title=title, show_header=False)
    result.add_column("key", style="bold")
    result.add_column("value")
    for key, value in rows:
        result.add_row(key, value)
    out.print(result)


def note(text: str) -> None:
    """A remark on stderr (salvage reports, overrides)."""
    console.print(Text.assemble(("note: ", "yellow"), text))


def warning(text: str) -> None:
    """A warning on stderr (a result the user should not trust blindly)."""
    console.print(Text.assemble(("warning: ", "yellow"), text))


_pending: list[str] = []


def on_success(text: str) -> None:
    """A note that holds only if the command succeeds (what its output replaced): shown at the end."""
    _pending.append(text)


def flush_success_notes() -> None:
    """Show the notes of a command that succeeded."""
    for text in _pending:
        note(text)
    _pending.clear()


def error(text: str) -> None:
    """The one line of a failed command, on stderr."""
    console.print(Text.assemble(("error: ", "bold red"), text), soft_wrap=True)
