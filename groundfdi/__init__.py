"""groundfdi: ground-station fault diagnosis for fixed-wing UAVs over MAVLink."""

__version__ = "0.1.0"
