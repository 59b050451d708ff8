"""Time-optimal retiming of joint paths (TOPP-RA; jerk-limited on a controller's grid), limits verified."""

from planner.timing.retime import retime

__all__ = ["retime"]
