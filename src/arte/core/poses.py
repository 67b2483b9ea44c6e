"""`PoseBuffer`: stamped poses kept in time order, bounded, looked up at a stamp.

The one buffer behind the loop's odometry history (`Arte.pose_at`: scans placed by
interpolation, TF's job), the tf edges of `io.stream.FrameTree` and the odometry queue of
`io.stream.CycleAssembler`. Poses may arrive in any order: each goes in at its stamp, after
those of the same stamp (arrival order breaks ties). Who decides that a clock stepped (a bag
looped, a clock restarted) calls `clear`: stamps from before the step mean nothing after it.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterator

from arte.core.errors import ConfigError
from arte.core.types import Pose, interpolate_pose


class PoseBuffer:
    """Poses in stamp order; beyond `keep` of them the oldest is dropped.

    Args:
        keep: most poses kept (None: unbounded; the caller bounds it, e.g. `drop_before`).
    """

    __slots__ = ("_poses", "_stamps", "keep")

    def __init__(self, keep: int | None = None) -> None:
        if keep is not None and (isinstance(keep, bool) or not isinstance(keep, int) or keep < 1):
            raise ConfigError(f"PoseBuffer keep must be an int >= 1 or None, got {keep!r}")
        self.keep = keep
        self._stamps: list[float] = []
        self._poses: list[Pose] = []

    def add(self, pose: Pose) -> None:
        """Insert `pose` at its stamp (after poses of the same stamp); drop the oldest pose if
        more than `keep` are held (so a pose older than all of a full buffer is not kept)."""
        t = pose.stamp_s
        if not self._stamps or t >= self._stamps[-1]:
            self._stamps.append(t)
            self._poses.append(pose)
        else:
            i = bisect.bisect_right(self._stamps, t)
            self._stamps.insert(i, t)
            self._poses.insert(i, pose)
        if self.keep is not None and len(self._stamps) > self.keep:
            del self._stamps[0], self._poses[0]

    def clear(self) -> None:
        """Forget every pose (after a clock step: the old stamps mean nothing now)."""
        self._stamps.clear()
        self._poses.clear()

    def __len__(self) -> int:
        return len(self._poses)

    def __bool__(self) -> bool:
        return bool(self._poses)

    def __iter__(self) -> Iterator[Pose]:
        return iter(self._poses)

    @property
    def first(self) -> Pose | None:
        """The earliest pose, or None when empty."""
        return self._poses[0] if self._poses else None

    @property
    def last(self) -> Pose | None:
        """The latest pose, or None when empty."""
        return self._poses[-1] if self._poses else None

    def at(self, stamp_s: float, max_gap_s: float) -> Pose | None:
        """The pose at `stamp_s`, interpolated between the two poses around it (None if they
        are more than `2 * max_gap_s` apart); outside the buffer, the end pose if it lies within
        `max_gap_s` of the stamp (no extrapolation), else None. None when empty."""
        if not self._poses:
            return None
        first, last = self._poses[0], self._poses[-1]
        if stamp_s <= first.stamp_s:
            return first if first.stamp_s - stamp_s <= max_gap_s else None
        if stamp_s >= last.stamp_s:
            return last if stamp_s - last.stamp_s <= max_gap_s else None
        i = bisect.bisect_right(self._stamps, stamp_s)
        a, b = self._poses[i - 1], self._poses[i]
        if b.stamp_s - a.stamp_s > 2 * max_gap_s:
            return None
        return interpolate_pose(a, b, stamp_s)

    def latest_at(self, stamp_s: float) -> Pose | None:
        """The latest pose stamped at or before `stamp_s` (the earliest if none is), as tf
        holds a dynamic edge between its updates; None when empty."""
        if not self._poses:
            return None
        i = bisect.bisect_right(self._stamps, stamp_s)
        return self._poses[max(i - 1, 0)]

    def first_stamp_from(self, stamp_s: float) -> float | None:
        """The stamp of the first pose stamped at or after `stamp_s`, or None if there is none."""
        j = bisect.bisect_left(self._stamps, stamp_s)
        return self._stamps[j] if j < len(self._stamps) else None

    def pop_through(self, stamp_s: float) -> list[Pose]:
        """Remove and return, oldest first, the poses stamped at or before `stamp_s`."""
        k = bisect.bisect_right(self._stamps, stamp_s)
        out = self._poses[:k]
        del self._stamps[:k], self._poses[:k]
        return out

    def drop_before(self, stamp_s: float) -> int:
        """Remove the poses stamped before `stamp_s`; returns how many."""
        k = bisect.bisect_left(self._stamps, stamp_s)
        if k:
            del self._stamps[:k], self._poses[:k]
        return k


__all__ = ["PoseBuffer"]
