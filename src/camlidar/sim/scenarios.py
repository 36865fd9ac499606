"""The list of scenario modules; importing one registers its scenarios."""

from __future__ import annotations

import importlib

SCENARIO_MODULES: tuple[str, ...] = (
    "motion_lrf", "pushbroom_rig", "spinning_lidar", "lrf_targets", "board_3d",
)


def load_all() -> None:
    """Import every scenario module."""
    for name in SCENARIO_MODULES:
        importlib.import_module(f"camlidar.sim.{name}")
