"""hopperflow.model."""
