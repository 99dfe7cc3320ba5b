"""Comparison with motion-capture ground truth: interpolation, errors, summaries, TUM files.

Mocap runs at 100-200 Hz, cameras at 20-30 Hz: the ground-truth pose at a frame's time is
interpolated between the two mocap samples around it (linearly in position, by spherical linear
interpolation of the unit quaternion in rotation, Shoemake 1985).
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import math
import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from feature_localizer.core.rigid_transform import FloatArray, quat_xyzw_to_matrix, RigidTransform


def slerp(q0: ArrayLike, q1: ArrayLike, u: float) -> FloatArray:
    """Interpolate unit quaternions ``[x, y, z, w]`` at ``u`` in [0, 1], the short way round."""
    a = np.asarray(q0, np.float64) / np.linalg.norm(q0)
    b = np.asarray(q1, np.float64) / np.linalg.norm(q1)
    dot = float(np.dot(a, b))
    if dot < 0.0:
        b, dot = -b, -dot
    if dot > 0.9995:  # nearly parallel: linear interpolation is exact to rounding
        q = a + u * (b - a)
        return q / np.linalg.norm(q)
    theta = math.acos(dot)
    q = (math.sin((1 - u) * theta) * a + math.sin(u * theta) * b) / math.sin(theta)
    return q / np.linalg.norm(q)


def interpolate_pose(p0: ArrayLike, q0: ArrayLike, p1: ArrayLike, q1: ArrayLike,
                     u: float) -> RigidTransform:
    """Pose a fraction ``u`` of the way from (p0, q0) to (p1, q1): linear and slerp."""
    position = (1 - u) * np.asarray(p0, np.float64) + u * np.asarray(p1, np.float64)
    return RigidTransform(quat_xyzw_to_matrix(slerp(q0, q1, u)), position)


@dataclass(frozen=True)
class PoseTrack:
    """Timestamped poses, for interpolation at other times.

    Attributes
    ----------
    stamps : ndarray, shape (N,), float64
        Seconds, strictly increasing.
    positions : ndarray, shape (N, 3)
    quats_xyzw : ndarray, shape (N, 4)
        Unit quaternions ``[x, y, z, w]``.

    """

    stamps: FloatArray
    positions: FloatArray
    quats_xyzw: FloatArray

    def __post_init__(self) -> None:
        """Check shapes and ordering."""
        n = len(self.stamps)
        if self.positions.shape != (n, 3) or self.quats_xyzw.shape != (n, 4):
            raise ValueError('stamps, positions (N×3) and quaternions (N×4) must agree')
        if n > 1 and not np.all(np.diff(self.stamps) > 0):
            raise ValueError('stamps must be strictly increasing')

    @classmethod
    def from_transforms(cls, stamps: Sequence[float],
                        transforms: Sequence[RigidTransform]) -> PoseTrack:
        """Track of poses given as transforms; samples are sorted and duplicates dropped."""
        order = np.argsort(np.asarray(stamps, np.float64), kind='stable')
        times = np.asarray(stamps, np.float64)[order]
        keep = np.concatenate([[True], np.diff(times) > 0]) if len(times) else np.zeros(0, bool)
        chosen = [transforms[i] for i, k in zip(order, keep, strict=True) if k]
        return cls(times[keep], np.array([T.t for T in chosen]).reshape(-1, 3),
                   np.array([T.quat_xyzw for T in chosen]).reshape(-1, 4))

    def __len__(self) -> int:
        """Return the number of samples."""
        return len(self.stamps)

    def interpolate(self, stamp: float, max_gap_s: float = 0.1) -> RigidTransform | None:
        """Pose at ``stamp``; None outside the track or across a gap over ``max_gap_s``."""
        if len(self.stamps) == 0 or not self.stamps[0] <= stamp <= self.stamps[-1]:
            return None
        i = int(np.searchsorted(self.stamps, stamp, side='right')) - 1
        if i >= len(self.stamps) - 1 or self.stamps[i] == stamp:
            return self._pose(min(i, len(self.stamps) - 1))
        t0, t1 = self.stamps[i], self.stamps[i + 1]
        if t1 - t0 > max_gap_s:
            return None
        return interpolate_pose(self.positions[i], self.quats_xyzw[i], self.positions[i + 1],
                                self.quats_xyzw[i + 1], (stamp - t0) / (t1 - t0))

    def _pose(self, i: int) -> RigidTransform:
        return RigidTransform(quat_xyzw_to_matrix(self.quats_xyzw[i]), self.positions[i].copy())


@dataclass(frozen=True)
class TimeJump:
    """What a ground-truth stream did when its time left the line it was on.

    Attributes
    ----------
    kind : str
        ``'discarded'``: samples far from the stream's time that the stream did not follow
        (a corrupt stamp) were dropped; ``'restarted'``: the stream went back in time and stayed
        there (a replay that loops, a simulated clock reset), so the buffer was emptied and
        restarted on the new time line; ``'resumed'``: the stream went on after a gap.
    from_s, to_s : float
        The newest stamp before, and the first stamp of the jump.
    samples : int
        Samples discarded (``'discarded'``) or held and then kept (otherwise).

    """

    kind: str
    from_s: float
    to_s: float
    samples: int

    def describe(self) -> str:
        """One line for a warning."""
        step = self.to_s - self.from_s
        if self.kind == 'discarded':
            return (f'discarded {self.samples} ground-truth sample(s) stamped {step:+.3f} s '
                    f'from the stream (at {self.from_s:.3f} s); the stream went on without them')
        if self.kind == 'restarted':
            return (f'ground-truth time jumped back by {-step:.3f} s (from {self.from_s:.3f} s '
                    f'to {self.to_s:.3f} s) and stayed there: buffer emptied, restarted on the '
                    'new time line')
        return f'ground truth resumed after a gap of {step:.3f} s (at {self.to_s:.3f} s)'


class PoseBuffer:
    """Poses arriving in time order (a live ground-truth stream), kept for ``horizon_s``.

    `interpolate` answers like `PoseTrack.interpolate`. Samples older than the horizon are
    dropped, so memory stays bounded on a long stream. A sample up to ``jump_s`` older than the
    newest is late and dropped (counted in `late`). A sample further away, ahead or behind, is
    held until the next `CONFIRMATIONS` samples tell whether the stream follows it: if they go
    on from the held one, the stream has jumped (back: the buffer restarts on the new time
    line; ahead: it resumes after a gap); if they go on from before, the held samples were
    outliers and are discarded. Either way `append` returns the `TimeJump`, for a warning.
    """

    #: Samples that must follow a jump for it to be taken as the stream's new time.
    CONFIRMATIONS = 3

    def __init__(self, horizon_s: float = 30.0, max_gap_s: float = 0.1,
                 jump_s: float = 1.0) -> None:
        self.horizon_s, self.max_gap_s, self.jump_s = horizon_s, max_gap_s, jump_s
        self._stamps: list[float] = []
        self._poses: list[RigidTransform] = []
        self._held: list[tuple[float, RigidTransform]] = []
        self.late = 0

    def __len__(self) -> int:
        """Return the number of samples held."""
        return len(self._stamps)

    @property
    def latest_stamp(self) -> float | None:
        """Stamp of the newest sample, None before the first."""
        return self._stamps[-1] if self._stamps else None

    def append(self, stamp: float, T: RigidTransform) -> TimeJump | None:
        """Add a sample (see the class docstring); return the jump it settled, if any."""
        if not math.isfinite(stamp):
            raise ValueError(f'stamp must be finite, got {stamp}')
        if self._held:
            return self._after_held(stamp, T)
        last = self.latest_stamp
        if last is None or last < stamp <= last + self.jump_s:
            self._keep(stamp, T)
        elif last - self.jump_s <= stamp <= last:
            self.late += 1
        else:
            self._held.append((stamp, T))
        return None

    def _after_held(self, stamp: float, T: RigidTransform) -> TimeJump | None:
        last = self.latest_stamp
        assert last is not None
        held_last = self._held[-1][0]
        if held_last < stamp <= held_last + self.jump_s:
            self._held.append((stamp, T))
            if len(self._held) <= self.CONFIRMATIONS:
                return None
            held, self._held = self._held, []
            kind = 'restarted' if held[0][0] < last else 'resumed'
            if kind == 'restarted':
                self._stamps.clear()
                self._poses.clear()
            for sample in held:
                self._keep(*sample)
            return TimeJump(kind, last, held[0][0], len(held))
        jump = TimeJump('discarded', last, self._held[0][0], len(self._held))
        self._held = []
        self.append(stamp, T)
        return jump

    def _keep(self, stamp: float, T: RigidTransform) -> None:
        self._stamps.append(stamp)
        self._poses.append(T)
        old = bisect.bisect_left(self._stamps, stamp - self.horizon_s)
        if old > 0:
            del self._stamps[:old], self._poses[:old]

    def interpolate(self, stamp: float) -> RigidTransform | None:
        """Pose at ``stamp``; None outside the samples held or across a gap over max_gap_s."""
        i = bisect.bisect_right(self._stamps, stamp) - 1
        if i < 0 or stamp > self._stamps[-1]:
            return None
        if self._stamps[i] == stamp:
            return self._poses[i]
        t0, t1 = self._stamps[i], self._stamps[i + 1]
        if t1 - t0 > self.max_gap_s:
            return None
        a, b = self._poses[i], self._poses[i + 1]
        return interpolate_pose(a.t, a.quat_xyzw, b.t, b.quat_xyzw, (stamp - t0) / (t1 - t0))


@dataclass(frozen=True)
class PoseError:
    """How far an estimated camera pose is from the true one.

    Attributes
    ----------
    position_m : float
        Euclidean distance of the camera centres, metres.
    position_rel_height : float
        ``position_m`` over the true camera's height above the ground plane.
    yaw_deg : float
        Difference of the headings (the image x axis projected on the ground), in [0, 180].
    tilt_deg : float
        Angle between the optical axes, degrees.
    rotation_deg : float
        Angle of the rotation between the two orientations, degrees.

    """

    position_m: float
    position_rel_height: float
    yaw_deg: float
    tilt_deg: float
    rotation_deg: float


def pose_error(T_world_est: RigidTransform, T_world_true: RigidTransform) -> PoseError:
    """Errors of an estimated camera pose against the true one (world frame, z up)."""
    distance = float(np.linalg.norm(T_world_est.t - T_world_true.t))
    height = float(T_world_true.t[2])
    yaw = abs(wrap_deg(heading_deg(T_world_est) - heading_deg(T_world_true)))
    cosine = float(np.clip(np.dot(T_world_est.R[:, 2], T_world_true.R[:, 2]), -1.0, 1.0))
    trace = float(np.trace(T_world_est.R.T @ T_world_true.R))
    rotation = math.degrees(math.acos(float(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))))
    return PoseError(distance, distance / height if height > 0 else math.inf, yaw,
                     math.degrees(math.acos(cosine)), rotation)


def heading_deg(T_world_cam: RigidTransform) -> float:
    """Heading of a camera: direction of its image x axis on the ground, degrees from world x."""
    x_axis = T_world_cam.R[:, 0]
    return math.degrees(math.atan2(x_axis[1], x_axis[0]))


def wrap_deg(angle: float) -> float:
    """Return an angle in degrees brought into [-180, 180)."""
    return (angle + 180.0) % 360.0 - 180.0


def rmse(values: Iterable[float]) -> float:
    """Root mean square of the values (NaN for none)."""
    array = np.asarray(list(values), np.float64)
    return float(np.sqrt(np.mean(array ** 2))) if len(array) else math.nan


def summarize(errors: Sequence[PoseError]) -> dict[str, float]:
    """RMSE, median and maximum of each error kind over frames (NaN without frames)."""
    summary: dict[str, float] = {}
    for name in ('position_m', 'position_rel_height', 'yaw_deg', 'tilt_deg', 'rotation_deg'):
        values = [getattr(e, name) for e in errors]
        summary[f'{name}_rmse'] = rmse(values)
        summary[f'{name}_median'] = float(np.median(values)) if values else math.nan
        summary[f'{name}_max'] = float(np.max(values)) if values else math.nan
    return summary


def write_tum(path: str | os.PathLike[str], stamps: Sequence[float],
              transforms: Sequence[RigidTransform]) -> None:
    """Write a trajectory in TUM format: ``timestamp tx ty tz qx qy qz qw`` per line.

    The format ``evo_ape tum gt.txt est.txt`` reads (Sturm et al. 2012).
    """
    lines = []
    for stamp, T in zip(stamps, transforms, strict=True):
        values = [*T.t, *T.quat_xyzw]
        lines.append(f'{stamp:.9f} ' + ' '.join(f'{v:.9f}' for v in values))
    Path(path).write_text('\n'.join(lines) + ('\n' if lines else ''))


def read_tum(path: str | os.PathLike[str]) -> tuple[FloatArray, list[RigidTransform]]:
    """Read a TUM trajectory written by `write_tum` (or any tool); '#' lines are comments."""
    stamps, transforms = [], []
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith('#'):
            continue
        values = [float(v) for v in line.split()]
        if len(values) != 8:
            raise ValueError(f'{path}:{number}: expected 8 numbers, got {len(values)}')
        stamps.append(values[0])
        transforms.append(RigidTransform.from_pose(values[1:4], values[4:8]))
    return np.array(stamps), transforms
