"""Errors of an estimated trajectory against a reference: per-step relative pose errors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from camlidar.data.trajectory import Trajectory
from camlidar.errors import InputFormatError
from camlidar.geometry import se3

__all__ = ["RelativePoseErrors", "attached_trajectory", "relative_pose_errors"]

F64 = NDArray[np.float64]


def attached_trajectory(
    trajectory: Trajectory, T_body_sensor: ArrayLike, sensor: str
) -> Trajectory:
    """Trajectory ``T_world_sensor = T_world_body @ T_body_sensor`` of a rigidly attached sensor
    (:meth:`Trajectory.attached`)."""
    return trajectory.attached(T_body_sensor, sensor)


@dataclass(frozen=True)
class RelativePoseErrors:
    """Per-step errors of ``estimate`` against ``reference`` at the estimate's stamps.

    Attributes:
        rotation_deg: (N-1,) angle of ``inv(dT_ref) @ dT_est`` per step, degrees.
        translation_m: (N-1,) norm of the translation difference of the steps, metres.
        ref_step_m: (N-1,) reference translation per step, metres.
        ref_angle_deg: (N-1,) reference rotation angle per step, degrees.
        est_step_m: (N-1,) estimated translation per step, metres.
        est_angle_deg: (N-1,) estimated rotation angle per step, degrees.
    """

    rotation_deg: F64
    translation_m: F64
    ref_step_m: F64
    ref_angle_deg: F64
    est_step_m: F64
    est_angle_deg: F64

    @property
    def drift_per_metre(self) -> float:
        """Summed translation error over the summed reference path length (dimensionless)."""
        return float(self.translation_m.sum() / max(self.ref_step_m.sum(), 1e-300))

    @property
    def rotation_deg_per_metre(self) -> float:
        """Summed rotation error over the reference path length, degrees per metre."""
        return float(self.rotation_deg.sum() / max(self.ref_step_m.sum(), 1e-300))


def relative_pose_errors(estimate: Trajectory, reference: Trajectory) -> RelativePoseErrors:
    """Compare the step motions ``inv(T_k) @ T_k+1`` of two trajectories of the same body.

    The reference is interpolated at the estimate's stamps (which must lie inside it); the
    world frames may differ (only relative motions are compared).
    """
    if len(estimate) < 2:
        raise InputFormatError("relative pose errors: the estimate needs at least two poses")
    ref = Trajectory(estimate.stamps, reference.interpolate(estimate.stamps),
                     reference.world, reference.body)
    dE = estimate.relative_motions()
    dR = ref.relative_motions()
    err = np.einsum("nji,njk->nik", dR[:, :3, :3], dE[:, :3, :3])
    rot = np.array([np.degrees(se3.rotation_angle(R)) for R in err])
    ang = np.array([np.degrees(se3.rotation_angle(T[:3, :3])) for T in dR])
    ang_e = np.array([np.degrees(se3.rotation_angle(T[:3, :3])) for T in dE])
    return RelativePoseErrors(
        rotation_deg=rot,
        translation_m=np.linalg.norm(dE[:, :3, 3] - dR[:, :3, 3], axis=1),
        ref_step_m=np.linalg.norm(dR[:, :3, 3], axis=1),
        ref_angle_deg=ang,
        est_step_m=np.linalg.norm(dE[:, :3, 3], axis=1),
        est_angle_deg=ang_e,
    )
