"""``python -m deltactl``: the command line."""

from deltactl.cli import console_main

console_main()
