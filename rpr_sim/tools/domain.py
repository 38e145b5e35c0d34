"""Claiming a free ROS_DOMAIN_ID (0-101) for one run, so that concurrent runs never cross-talk."""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
from pathlib import Path

LOCK_DIR = Path(tempfile.gettempdir()) / "rpr_arm_domains"
FIRST, LAST = 1, 101  # 0 is ROS's default: left to the user's own graph


class DomainClaim:
    """An exclusive lock on one domain id, held until release() (or process exit)."""

    def __init__(self, domain_id: int, handle):
        self.domain_id = domain_id
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None

    def __enter__(self) -> DomainClaim:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def claim_domain(preferred: int | None = None) -> DomainClaim:
    """Lock a domain id nobody else (in rpr_arm) is using. Raises RuntimeError if all are taken."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    if preferred is not None:
        if not 0 <= preferred <= 101:
            raise ValueError(f"ROS_DOMAIN_ID must be in 0-101, got {preferred}")
        candidates = [preferred]
    else:
        candidates = list(range(FIRST, LAST + 1))
        random.Random(os.getpid()).shuffle(candidates)
    for d in candidates:
        handle = open(LOCK_DIR / f"{d}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return DomainClaim(d, handle)
    raise RuntimeError("every ROS_DOMAIN_ID in 1-101 is in use by other rpr_arm runs"
                       if preferred is None else f"ROS_DOMAIN_ID {preferred} is in use by another rpr_arm run")
