"""``python -m ferlctl``: the same entry point as the console script."""

from ferlctl.cli.app import main

main()
