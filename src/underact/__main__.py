"""``python -m underact``: the command-line interface."""

from underact.cli.main import main

main()
