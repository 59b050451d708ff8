"""Time-optimal retiming of joint paths (TOPP-RA) with verified limits."""

from planner.timing.retime import retime

__all__ = ["retime"]
