"""The command line (``ferlctl``): the typer app is :mod:`ferlctl.cli.app`, one module per command group beside it."""
