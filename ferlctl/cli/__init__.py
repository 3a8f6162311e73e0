"""The command line (``ferlctl``): see :mod:`ferlctl.cli.app`."""

from __future__ import annotations

from ferlctl.cli.app import app, main

__all__ = ["app", "main"]
