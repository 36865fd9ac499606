"""Stamped SE(3) poses with interpolation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

from camlidar.data._checks import as_float_array
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3

__all__ = ["Trajectory"]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Poses ``T_world_body`` of a moving body at increasing times.

    Attributes:
        stamps: (N,) strictly increasing times in seconds.
        T_world_body: (N, 4, 4) poses mapping body-frame points into the world frame.
        world: name of the fixed frame.
        body: name of the moving frame.
    """

    stamps: NDArray[np.float64]
    T_world_body: NDArray[np.float64]
    world: str = "world"
    body: str = "base"

    def __post_init__(self) -> None:
        stamps = as_float_array(self.stamps, "trajectory stamps", (None,))
        # finite=False here: validate_transform below names the first bad pose by index.
        poses = as_float_array(self.T_world_body, "trajectory poses", (None, 4, 4), finite=False)
        if poses.shape[0] != stamps.shape[0]:
            raise InputFormatError(
                f"trajectory: {stamps.shape[0]} stamps but {poses.shape[0]} poses"
            )
        if stamps.shape[0] < 1:
            raise InsufficientDataError("trajectory: no poses")
        if np.any(np.diff(stamps) <= 0):
            raise InputFormatError("trajectory stamps: must be strictly increasing")
        for i, T in enumerate(poses):
            se3.validate_transform(T, f"trajectory pose {i}")
        object.__setattr__(self, "stamps", stamps)
        object.__setattr__(self, "T_world_body", poses)

    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    @property
    def positions_xyz(self) -> NDArray[np.float64]:
        """(N, 3) body origins in the world frame."""
        return self.T_world_body[:, :3, 3]

    def interpolate(self, t: ArrayLike) -> NDArray[np.float64]:
        """Poses at times ``t``: (M,) -> (M, 4, 4); a scalar gives (4, 4).

        Rotation by spherical linear interpolation, translation linearly, between the two
        bracketing poses. Times outside ``[stamps[0], stamps[-1]]`` raise
        :class:`InputFormatError`: extrapolating a trajectory silently is a common source of
        wrong calibrations.
        """
        ts = np.asarray(t, dtype=np.float64)
        scalar = ts.ndim == 0
        ts = ts.reshape(-1)
        if not np.all(np.isfinite(ts)):
            raise InputFormatError("interpolation times: contain NaN or infinity")
        lo, hi = self.stamps[0], self.stamps[-1]
        if ts.size and (ts.min() < lo - 1e-9 or ts.max() > hi + 1e-9):
            raise InputFormatError(
                f"interpolation times [{ts.min():.6f}, {ts.max():.6f}] s fall outside the "
                f"trajectory's [{lo:.6f}, {hi:.6f}] s"
            )
        ts = np.clip(ts, lo, hi)
        out = np.empty((ts.size, 4, 4))
        out[:] = np.eye(4)
        if len(self) == 1:
            out[:] = self.T_world_body[0]
        else:
            slerp = Slerp(self.stamps, Rotation.from_matrix(self.T_world_body[:, :3, :3]))
            out[:, :3, :3] = slerp(ts).as_matrix()
            for k in range(3):
                out[:, k, 3] = np.interp(ts, self.stamps, self.T_world_body[:, k, 3])
        return out[0] if scalar else out

    def relative_motions(self) -> NDArray[np.float64]:
        """(N-1, 4, 4) body motions ``T_bi_bj = inv(T_world_bi) @ T_world_bj`` between samples."""
        P = self.T_world_body
        inv = np.linalg.inv(P[:-1])
        return np.einsum("nij,njk->nik", inv, P[1:])

    def attached(self, T_body_sensor: ArrayLike, sensor: str,
                 what: str = "T_body_sensor") -> Trajectory:
        """Poses ``T_world_sensor = T_world_body @ T_body_sensor`` of a sensor rigidly
        mounted on the body by the (4, 4) ``T_body_sensor``, at the same stamps, named
        ``sensor``; ``what`` names the mounting in errors (InputFormatError)."""
        T = se3.validate_transform(T_body_sensor, what)
        poses = np.einsum("nij,jk->nik", self.T_world_body, T)
        return Trajectory(self.stamps, poses, self.world, sensor)
