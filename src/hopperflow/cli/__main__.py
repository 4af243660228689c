"""python -m hopperflow.cli: the command line."""

from hopperflow.cli import main

main()
