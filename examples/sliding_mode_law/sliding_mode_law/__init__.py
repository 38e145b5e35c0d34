"""A sliding-mode joint-space law for rpr_arm, registered as the scheme ``sliding_mode``."""

from sliding_mode_law.law import SlidingMode

__all__ = ["SlidingMode"]
