"""A rigid transform between two named frames, with its uncertainty."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from camlidar.errors import InputFormatError
from camlidar.geometry import se3

__all__ = ["UNOBSERVED_VARIANCE", "Extrinsic"]

# A covariance direction with at least this variance (a 100 m or 100 rad one-sigma) is a
# direction the data do not determine: the motion methods hold it at the start and give it a
# variance of 1e6 (optim.handeye_refine.UNOBSERVABLE_VARIANCE); no estimate is this loose.
UNOBSERVED_VARIANCE = 1.0e4


@dataclass(frozen=True, eq=False)
class Extrinsic:
    """``T`` maps points of frame ``child`` into frame ``parent``: ``p_parent = T @ p_child``.

    Attributes:
        T: (4, 4) float64 rigid transform ``T_parent_child``.
        parent: name of the frame points are mapped into (e.g. ``"cam0"``).
        child: name of the frame points come from (e.g. ``"lidar"``).
        covariance: (6, 6) covariance of the left perturbation ``xi = (rho, phi)`` in the
            parent frame (see :mod:`camlidar.geometry.se3`), or ``None`` when unknown.
    """

    T: NDArray[np.float64]
    parent: str
    child: str
    covariance: NDArray[np.float64] | None = field(default=None)

    def __post_init__(self) -> None:
        name = f"T_{self.parent}_{self.child}"
        if not self.parent or not self.child:
            raise InputFormatError("extrinsic: parent and child frame names must be non-empty")
        T = se3.validate_transform(self.T, name)
        T = T.copy()
        R = T[:3, :3]
        # Re-orthonormalise rotations read from short decimals; leave exact ones bit for bit
        # so a saved result loads back equal.
        if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-12:
            U, _, Vt = np.linalg.svd(R)
            T[:3, :3] = U @ Vt
        T.setflags(write=False)
        object.__setattr__(self, "T", T)
        if self.covariance is not None:
            C = se3.validate_covariance(self.covariance, f"covariance of {name}").copy()
            C.setflags(write=False)
            object.__setattr__(self, "covariance", C)

    @property
    def name(self) -> str:
        """``T_parent_child``, the conventional variable name of this transform."""
        return f"T_{self.parent}_{self.child}"

    @property
    def R(self) -> NDArray[np.float64]:
        """(3, 3) rotation block."""
        return self.T[:3, :3]

    @property
    def t(self) -> NDArray[np.float64]:
        """(3,) translation: the child origin expressed in the parent frame, metres."""
        return self.T[:3, 3]

    def xyz_rpy(self) -> NDArray[np.float64]:
        """(6,) ``(x, y, z, roll, pitch, yaw)``, convention of :mod:`camlidar.geometry.se3`."""
        return se3.xyz_rpy_from_transform(self.T)

    def quaternion_xyzw(self) -> NDArray[np.float64]:
        """(4,) unit quaternion of R in (x, y, z, w) order, w >= 0."""
        return se3.quat_xyzw_from_matrix(self.R)

    def sigma(self) -> NDArray[np.float64] | None:
        """(6,) one-sigma of (rho, phi) in metres and radians, or ``None``."""
        if self.covariance is None:
            return None
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    def held_covariance(self) -> tuple[NDArray[np.float64], int] | None:
        """The (6, 6) covariance with its unobservable directions held, and their count.

        Directions with a variance of at least :data:`UNOBSERVED_VARIANCE` are removed (the
        eigen-directions of the covariance), so what is left is the uncertainty of the
        determined part with the undetermined one fixed where the method held it. Read per
        axis, the full covariance would spread the huge variance into every axis the held
        direction is not exactly orthogonal to (an estimated null direction is tilted a
        little). ``None`` when there is no covariance.
        """
        if self.covariance is None:
            return None
        lam, V = np.linalg.eigh(0.5 * (self.covariance + self.covariance.T))
        keep = lam < UNOBSERVED_VARIANCE
        held = (V[:, keep] * np.clip(lam[keep], 0.0, None)) @ V[:, keep].T
        return held, int(np.count_nonzero(~keep))

    def inverse(self) -> Extrinsic:
        """The same transform read the other way: ``T_child_parent`` with its covariance."""
        cov = None
        if self.covariance is not None:
            cov = se3.inverse_covariance(self.T, self.covariance)
        return Extrinsic(se3.inverse(self.T), self.child, self.parent, cov)

    def compose(self, other: Extrinsic) -> Extrinsic:
        """``T_a_b @ T_b_c`` for ``self = T_a_b`` and ``other = T_b_c``; frames must chain."""
        if self.child != other.parent:
            raise InputFormatError(
                f"cannot compose {self.name} with {other.name}: frame {self.child!r} "
                f"does not match {other.parent!r}"
            )
        cov = None
        if self.covariance is not None or other.covariance is not None:
            cov = se3.compose_covariance(self.T, self.covariance, other.covariance)
        return Extrinsic(self.T @ other.T, self.parent, other.child, cov)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Extrinsic):
            return NotImplemented
        same_cov = (self.covariance is None and other.covariance is None) or (
            self.covariance is not None
            and other.covariance is not None
            and np.array_equal(self.covariance, other.covariance)
        )
        return (
            self.parent == other.parent
            and self.child == other.child
            and np.array_equal(self.T, other.T)
            and same_cov
        )

    __hash__ = None  # type: ignore[assignment]
