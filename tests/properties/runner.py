"""ferlctl run in this process, exactly as ``main()`` runs it, with any escaping exception kept as a traceback."""

from __future__ import annotations

import contextlib
import io
import sys
import traceback

from tests.conftest import Result


def invoke(*args: object) -> Result:
    """Run ``ferlctl ARGS`` through the console entry point; an exception that escapes it is code -1 (a traceback)."""
    from ferlctl.cli import display
    from ferlctl.cli.app import main

    stdout, stderr = io.StringIO(), io.StringIO()
    argv, width = sys.argv, display.console.width
    sys.argv = ["ferlctl", *map(str, args)]
    display.console.width = 1000  # as a wide terminal: every message and warning on one line, as COLUMNS=200 does
    code: int
    try:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                main()
                code = 0
            except SystemExit as done:
                code = done.code if isinstance(done.code, int) else (0 if done.code is None else 1)
            except BaseException:
                code = -1
                stderr.write(traceback.format_exc())
    finally:
        sys.argv, display.console.width = argv, width
        display._pending.clear()  # a failed run's success notes must not leak into the next run
    return Result(code, stdout.getvalue(), stderr.getvalue())
