"""hopperflow.measure."""
