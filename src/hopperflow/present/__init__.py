"""hopperflow.present."""
