"""python -m hopperflow.cli: the command line."""

from . import main

main()
