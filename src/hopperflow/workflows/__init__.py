"""hopperflow.workflows."""
