"""Scan–image observations: 3D lidar clouds with the images a camera (or rig) took with them."""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from camlidar.data.rolling_shutter import camera_rows, points_at_row_times
from camlidar.data.sensors import Image, PointCloud
from camlidar.data.views import LaserView
from camlidar.errors import InputFormatError, InsufficientDataError
from camlidar.geometry import se3

__all__ = ["MOTION_SOURCES", "ScanImageFrame", "ScanImageObservations"]

# Where the lidar's velocity at each image (ScanImageFrame.lidar_twist_at_image) comes from:
# what the clock offset and the rolling shutter tell a user whose data lack it.
MOTION_SOURCES = ("read a ROS bag with --odometry-topic (or --world-frame), KITTI raw with "
                  "deskew=true, or simulate with speed/yaw_rate")


@dataclass(frozen=True, eq=False)
class ScanImageFrame:
    """One lidar sweep and the image of each camera of the rig taken with it.

    Attributes:
        cloud: the sweep, points in the lidar frame (``cloud.frame``), with reflectivity in
            ``cloud.intensity`` when the sensor reports it.
        images: one :class:`Image` per camera, in the order of
            :attr:`ScanImageObservations.cameras`; ``images[i].frame`` names camera i.
        label: short text naming the frame (file stem, index).
        T_lidar_at_image: ``None`` when every image was taken with the sweep (one trigger);
            else one (4, 4) per camera mapping the cloud's points into the lidar frame *at
            that camera's image time* — the lidar's own motion between the cloud's time and
            the image's, for rig cameras on separate clocks on a moving vehicle (from its
            poses; identity where the times agree).
        lidar_twist_at_image: ``None`` when the lidar's motion is not known; else one (6,)
            per camera, the lidar's velocity at that camera's image time in the lidar frame
            of then, ``(v, omega)`` in m/s and rad/s: ``T_world_lidar(t + dt) ~=
            T_world_lidar(t) @ se3_exp(dt * twist)``. What a camera-lidar clock offset does
            to the points (method option ``estimate_clock_offset``); from the poses that
            deskewed the sweep.
    """

    cloud: PointCloud
    images: tuple[Image, ...]
    label: str = ""
    T_lidar_at_image: tuple[NDArray[np.float64], ...] | None = None
    lidar_twist_at_image: tuple[NDArray[np.float64], ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "images", tuple(self.images))
        if not self.images:
            raise InputFormatError(f"scan-image frame {self.label!r}: needs at least one image")
        if self.T_lidar_at_image is not None:
            Ts = tuple(se3.validate_transform(T, f"scan-image frame {self.label!r}: "
                                              f"T_lidar_at_image[{i}]")
                       for i, T in enumerate(self.T_lidar_at_image))
            if len(Ts) != len(self.images):
                raise InputFormatError(
                    f"scan-image frame {self.label!r}: {len(Ts)} T_lidar_at_image for "
                    f"{len(self.images)} images"
                )
            object.__setattr__(self, "T_lidar_at_image", Ts)
        if self.lidar_twist_at_image is not None:
            tw = tuple(np.asarray(v, dtype=np.float64) for v in self.lidar_twist_at_image)
            what = f"scan-image frame {self.label!r}: lidar_twist_at_image"
            if len(tw) != len(self.images):
                raise InputFormatError(f"{what}: {len(tw)} twists for {len(self.images)} images")
            for i, v in enumerate(tw):
                if v.shape != (6,) or not np.all(np.isfinite(v)):
                    raise InputFormatError(
                        f"{what}[{i}]: expected 6 finite numbers (v m/s, omega rad/s)")
            object.__setattr__(self, "lidar_twist_at_image", tw)

    def twists(self, what: str) -> tuple[NDArray[np.float64], ...]:
        """``lidar_twist_at_image``, or an InputFormatError saying that ``what`` (e.g. "a
        clock offset") needs it and how to get it (:data:`MOTION_SOURCES`)."""
        if self.lidar_twist_at_image is None:
            raise InputFormatError(
                f"scan-image frame {self.label!r}: {what} needs the lidar's motion at each "
                f"image ({MOTION_SOURCES}, as for the calibration)"
            )
        return self.lidar_twist_at_image

    def points_for_camera(self, i: int) -> NDArray[np.float64]:
        """(N, 3) the cloud's points in the lidar frame at camera ``i``'s image time."""
        if self.T_lidar_at_image is None:
            return self.cloud.xyz
        return se3.transform_points(self.T_lidar_at_image[i], self.cloud.xyz)


@dataclass(frozen=True, eq=False)
class ScanImageObservations:
    """Scan–image pairs for targetless calibration of a camera rig against a 3D lidar.

    The unknown is ``T_rig_lidar`` where the rig frame is camera 0's frame; every other
    camera i is tied to it by the known ``T_cam_rig[i]`` (identity for camera 0), so one
    estimate serves the whole rig (seed 002 used all cameras of one head at once).

    Attributes:
        cameras: camera models (``camlidar.geometry.camera``), one per camera; ``frame`` of
            each names it.
        T_cam_rig: (4, 4) per camera: maps rig (= camera 0) points into camera i.
        frames: the sweeps with their images.
        lidar_frame: name of the lidar frame.
        nominal: (4, 4) ``T_rig_lidar`` to start from when the caller gives no initial
            guess (a design value, or the extrinsic shipped with a recording), or ``None``.
        nominal_source: where ``nominal`` came from (shown in diagnostics).
    """

    cameras: tuple[Any, ...]
    T_cam_rig: tuple[NDArray[np.float64], ...]
    frames: tuple[ScanImageFrame, ...]
    lidar_frame: str = "lidar"
    nominal: NDArray[np.float64] | None = None
    nominal_source: str = ""

    def __post_init__(self) -> None:
        cams = tuple(self.cameras)
        if not cams:
            raise InputFormatError("scan-image data: needs at least one camera")
        Ts = tuple(
            se3.validate_transform(T, f"T_{c.frame}_rig")
            for T, c in zip(self.T_cam_rig, cams, strict=False)
        )
        if len(Ts) != len(cams):
            raise InputFormatError(
                f"scan-image data: {len(cams)} cameras but {len(self.T_cam_rig)} T_cam_rig"
            )
        if not np.allclose(Ts[0], np.eye(4), atol=1e-12):
            raise InputFormatError("scan-image data: T_cam_rig[0] must be the identity")
        names = [c.frame for c in cams]
        if len(set(names)) != len(names):
            raise InputFormatError(f"scan-image data: camera frames repeat: {names}")
        frames = tuple(self.frames)
        if not frames:
            raise InsufficientDataError("scan-image data: no frames")
        for fr in frames:
            if len(fr.images) != len(cams):
                raise InputFormatError(
                    f"scan-image frame {fr.label!r}: {len(fr.images)} images for "
                    f"{len(cams)} cameras"
                )
            for img, cam in zip(fr.images, cams, strict=False):
                if img.frame != cam.frame:
                    raise InputFormatError(
                        f"scan-image frame {fr.label!r}: image frame {img.frame!r} does not "
                        f"match camera {cam.frame!r}"
                    )
                if img.shape != (cam.height, cam.width):
                    raise InputFormatError(
                        f"scan-image frame {fr.label!r}: image {img.shape} but camera "
                        f"{cam.frame} is {cam.height}x{cam.width}"
                    )
        object.__setattr__(self, "cameras", cams)
        object.__setattr__(self, "T_cam_rig", Ts)
        object.__setattr__(self, "frames", frames)
        if self.nominal is not None:
            object.__setattr__(
                self, "nominal", se3.validate_transform(self.nominal, "nominal T_rig_lidar")
            )

    @property
    def rig_frame(self) -> str:
        """Name of the rig frame (camera 0's optical frame)."""
        return str(self.cameras[0].frame)

    def subset(
        self, frames: list[int] | None = None, cameras: list[int] | None = None
    ) -> ScanImageObservations:
        """The same data restricted to some frames and/or cameras (camera order kept).

        When camera 0 is dropped the first kept camera becomes the rig and ``T_cam_rig`` and
        ``nominal`` are re-expressed for it.
        """
        fi = list(range(len(self.frames))) if frames is None else list(frames)
        ci = list(range(len(self.cameras))) if cameras is None else list(cameras)
        for i in fi:
            if not 0 <= i < len(self.frames):
                raise InputFormatError(f"frame index {i}: data has {len(self.frames)} frames")
        for i in ci:
            if not 0 <= i < len(self.cameras):
                raise InputFormatError(f"camera index {i}: data has {len(self.cameras)} cameras")
        if not fi or not ci:
            raise InsufficientDataError("subset: no frames or no cameras selected")
        for what, idx in (("frame", fi), ("camera", ci)):
            if len(set(idx)) != len(idx):
                # a repeated frame would count as independent data
                raise InputFormatError(f"subset: a {what} index repeats: {idx}")
        T_new0_rig = self.T_cam_rig[ci[0]]
        T_rig_new0 = se3.inverse(T_new0_rig)
        Ts = tuple(self.T_cam_rig[i] @ T_rig_new0 for i in ci)
        Ts = (np.eye(4), *Ts[1:])
        nominal = None if self.nominal is None else T_new0_rig @ self.nominal

        def frame(k: int) -> ScanImageFrame:
            fr = self.frames[k]
            motions, twists = fr.T_lidar_at_image, fr.lidar_twist_at_image
            return ScanImageFrame(fr.cloud, tuple(fr.images[i] for i in ci), fr.label,
                                  None if motions is None else tuple(motions[i] for i in ci),
                                  None if twists is None else tuple(twists[i] for i in ci))

        return ScanImageObservations(
            cameras=tuple(self.cameras[i] for i in ci),
            T_cam_rig=Ts,
            frames=tuple(frame(k) for k in fi),
            lidar_frame=self.lidar_frame,
            nominal=nominal,
            nominal_source=self.nominal_source,
        )

    def at_clock_offset(self, offset_s: float) -> ScanImageObservations:
        """The same data with every image taken ``offset_s`` seconds later on the lidar's
        clock than its stamp: each camera's points move on by ``se3_exp(-offset_s *
        twist)`` (``T_lidar_at_image`` composed with it), as the histogram costs apply an
        estimated clock offset. Raises InputFormatError when a frame has no twists."""
        frames = []
        for fr in self.frames:
            twists = fr.twists("a clock offset")
            before = fr.T_lidar_at_image or tuple(np.eye(4) for _ in fr.images)
            moved = tuple(se3.se3_exp(-float(offset_s) * xi) @ T
                          for xi, T in zip(twists, before, strict=True))
            frames.append(replace(fr, T_lidar_at_image=moved))
        return replace(self, frames=tuple(frames))

    def laser_views(self, result: Any = None) -> list[LaserView]:
        """One view per (frame, camera): the image and the sweep's points in the lidar frame
        (at that camera's image time, :meth:`ScanImageFrame.points_for_camera`); with a
        ``result`` that estimated a clock offset (``CalibrationResult.clock_offset_ms``), at
        the images' times on the lidar's clock (:meth:`at_clock_offset`); with one for a
        rolling shutter (``CalibrationResult.rolling_shutter_s``), each point at the time
        of the row the result's extrinsic puts it on."""
        clock = None if result is None else result.clock_offset_ms()
        obs = self if clock is None else self.at_clock_offset(clock[0] / 1000.0)
        readout = 0.0 if result is None else result.rolling_shutter_s()
        views = []
        for fr in obs.frames:
            for i, (img, cam) in enumerate(zip(fr.images, obs.cameras, strict=False)):
                P = fr.points_for_camera(i)
                if readout > 0.0:
                    P = obs._at_row_times(fr, i, P, result, readout)
                views.append(
                    LaserView(
                        image=img,
                        camera=cam,
                        P_sensor=P,
                        sensor_frame=obs.lidar_frame,
                        label=f"{fr.label} {cam.frame}".strip(),
                    )
                )
        return views

    def _at_row_times(self, fr: ScanImageFrame, i: int, P: NDArray[np.float64], result: Any,
                      readout: float) -> NDArray[np.float64]:
        """Camera ``i``'s points of ``fr`` at their rows' times under ``result``'s extrinsic
        (a rolling shutter of ``readout`` s; :mod:`camlidar.data.rolling_shutter`)."""
        twist = fr.twists("a rolling shutter")[i]
        cam = self.cameras[i]
        T = result.get(cam.frame, self.lidar_frame).T
        return points_at_row_times(P, twist,
                                   partial(camera_rows, T, cam), int(cam.height), readout)
