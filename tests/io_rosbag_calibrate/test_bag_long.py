"""A long 3D-lidar bag: the sweeps are paired by their stamps, a spread of them is chosen
(``frames`` / ``max_frames``, at most 20 by default) and only those are decoded."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_calibrate_support import CAM, CLOUD, ODOM, decoded, write_scan_image_bag

from camlidar.cli.main import main
from camlidar.data.scan_image import ScanImageObservations
from camlidar.errors import InputFormatError
from camlidar.io import rosbag
from camlidar.io.rosbag_dataset import DEFAULT_MAX_FRAMES, read_bag_observations
from camlidar.sim.registry import get_scenario

N_SWEEPS = 25
STEP = 0.5  # seconds between the sweeps


@pytest.fixture(scope="module")
def long_bag(tmp_path_factory: Any) -> Path:
    """25 sweeps 0.5 s apart (the three simulated ones over and over), each with its image."""
    sim = get_scenario("spinning-lidar").simulate(
        seed=3, n_scans=3, scene="garage", width=200, height=80, lidar="vlp16")
    obs: ScanImageObservations = sim.observations
    frames = []
    for k in range(N_SWEEPS):
        f = obs.frames[k % 3]
        t = STEP * k
        frames.append(dataclasses.replace(
            f, cloud=dataclasses.replace(f.cloud, stamp=t),
            images=tuple(dataclasses.replace(img, stamp=t) for img in f.images)))
    long = dataclasses.replace(obs, frames=tuple(frames))
    return write_scan_image_bag(tmp_path_factory.mktemp("long") / "run", "sqlite3", long)


def _counting(monkeypatch: Any) -> dict[str, int]:
    """Count the clouds and images the reader decodes."""
    calls = {"cloud": 0, "image": 0}
    cloud, image = rosbag._point_cloud, rosbag._raw_image

    def count_cloud(*a: Any, **k: Any) -> Any:
        calls["cloud"] += 1
        return cloud(*a, **k)

    def count_image(*a: Any, **k: Any) -> Any:
        calls["image"] += 1
        return image(*a, **k)

    monkeypatch.setattr(rosbag, "_point_cloud", count_cloud)
    monkeypatch.setattr(rosbag, "_raw_image", count_image)
    return calls


def _opts(**extra: Any) -> dict[str, Any]:
    return {"kind": "scan-image", "camera_topic": CAM, "lidar_topic": CLOUD, **extra}


def _sweeps(obs: ScanImageObservations, first: int = 0) -> list[int]:
    """Which of the 25 sweeps each frame is (from its stamp); ``first``: the first sweep
    read (time_range), from which the labels count."""
    t = [f.cloud.stamp - decoded(0.0) for f in obs.frames]
    sweeps = [round(x / STEP) for x in t]
    assert all(abs(x - STEP * k) < 1e-6 for x, k in zip(t, sweeps, strict=True))
    for f, k in zip(obs.frames, sweeps, strict=True):
        assert f.images[0].stamp == f.cloud.stamp
        assert f.label == f"{k - first:04d}"  # the sweep's position among those read
    return sweeps


def test_by_default_twenty_spread_over_the_recording_and_only_those_decoded(
        long_bag: Path, monkeypatch: Any) -> None:
    calls = _counting(monkeypatch)
    obs = read_bag_observations(long_bag, _opts())
    assert DEFAULT_MAX_FRAMES == 20
    want = [int(i) for i in np.linspace(0, N_SWEEPS - 1, 20).round()]
    assert _sweeps(obs) == want and want[0] == 0 and want[-1] == N_SWEEPS - 1
    assert calls == {"cloud": 20, "image": 20}
    assert obs.frames_report == ("using 20 of 25 sweeps, spread over the recording "
                                 "(max_frames=20 by default; --data-option max_frames=N or "
                                 "frames=a:b)")
    assert obs.sync_report.kept == N_SWEEPS  # every sweep paired, by its stamp


def test_frames_and_max_frames_choose_which(long_bag: Path, monkeypatch: Any) -> None:
    calls = _counting(monkeypatch)
    obs = read_bag_observations(long_bag, _opts(frames="4:10"))
    assert _sweeps(obs) == [4, 5, 6, 7, 8, 9] and calls == {"cloud": 6, "image": 6}
    assert obs.frames_report.startswith("using 6 of 25 sweeps")
    assert "chosen by the frames / max_frames options" in obs.frames_report
    obs = read_bag_observations(long_bag, _opts(max_frames=3))
    assert _sweeps(obs) == [0, 12, 24]
    obs = read_bag_observations(long_bag, _opts(frames="0:25", max_frames=25))
    assert _sweeps(obs) == list(range(N_SWEEPS)) and obs.frames_report is None
    with pytest.raises(InputFormatError, match="index 30 out of range"):
        read_bag_observations(long_bag, _opts(frames="30"))
    with pytest.raises(InputFormatError, match="max_frames: expected a positive integer"):
        read_bag_observations(long_bag, _opts(max_frames=0))
    with pytest.raises(InputFormatError, match="frames do not apply to motion-lrf"):
        read_bag_observations(long_bag, {"kind": "motion-lrf", "camera_topic": CAM,
                                         "odometry_topic": ODOM, "frames": "0:3"})


def test_the_commands_say_which_sweeps_they_used(long_bag: Path, tmp_path: Path,
                                              capsys: Any) -> None:
    out = tmp_path / "r.yaml"
    rc = main(["calibrate", "mi", str(long_bag), "global_search=false", "--camera-topic", CAM,
               "--lidar-topic", CLOUD, "--data-option", "max_frames=4", "-o", str(out)])
    assert rc == 0 and out.exists()
    printed = capsys.readouterr().out
    assert "sync: kept 25 camera-lidar pairs" in printed
    assert "frames: using 4 of 25 sweeps, spread over the recording" in printed
    # The report reads the bag the same way and says so too.
    html = tmp_path / "r.html"
    rc = main(["report", str(out), str(long_bag), "--camera-topic", CAM, "--lidar-topic",
               CLOUD, "--data-option", "max_frames=4", "-o", str(html)])
    assert rc == 0 and html.exists()
    assert "frames: using 4 of 25 sweeps" in capsys.readouterr().out


def test_time_range_reads_only_that_part_of_the_recording(long_bag: Path,
                                                          monkeypatch: Any) -> None:
    calls = _counting(monkeypatch)
    # seconds from the bag's first message (here sweep 0): sweeps at 2.0 ... 5.5 s
    obs = read_bag_observations(long_bag, _opts(time_range="2:6"))
    assert _sweeps(obs, first=4) == list(range(4, 12)) and calls == {"cloud": 8, "image": 8}
    assert obs.sync_report.kept == 8 and obs.frames_report is None
    assert _sweeps(read_bag_observations(long_bag, _opts(time_range=":1.2"))) == [0, 1, 2]
    late = read_bag_observations(long_bag, _opts(time_range=[11.5, None]))
    assert _sweeps(late, first=23) == [23, 24]
    for bad in ("6:2", "a:b", "-1:3"):
        with pytest.raises(InputFormatError, match="option time_range"):
            read_bag_observations(long_bag, _opts(time_range=bad))
