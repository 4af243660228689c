"""hopperflow: DEM simulation of granular discharge from hoppers and the Beverloo-law analysis."""

__version__ = "0.1.0"
