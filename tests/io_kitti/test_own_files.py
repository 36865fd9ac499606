"""A ``dataset.yaml`` over a user's own clouds and images (README, "Your own files")."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml

from camlidar.cli.main import main
from camlidar.data.sensors import PointCloud
from camlidar.errors import InputFormatError
from camlidar.geometry import se3
from camlidar.geometry.camera import camera_to_dict
from camlidar.io.calibration_file import load_result
from camlidar.io.cloud_file import read_cloud
from camlidar.io.dataset import load_dataset
from camlidar.sim.spinning_lidar import simulate_spinning_lidar

README = Path(__file__).resolve().parents[2] / "README.md"


def _readme_example(kind: str = "scan-image") -> str:
    """The ``dataset.yaml`` block of ``kind`` in the README's "Your own files", verbatim."""
    if not README.is_file():
        pytest.skip("README.md is not beside the tests")
    part = README.read_text(encoding="utf-8").split("### Your own files\n", 1)
    assert len(part) == 2, "README has no 'Your own files' section"
    section = part[1].split("\n### ", 1)[0]
    blocks = [b.split("```", 1)[0] for b in section.split("```yaml\n")[1:]]
    (text,) = [b for b in blocks if f"\nkind: {kind}\n" in b]
    return text


def _write_ascii_pcd(path: Path, cloud: PointCloud) -> None:
    assert cloud.intensity is not None
    rows = np.column_stack([cloud.xyz, cloud.intensity])
    head = (
        "VERSION 0.7\nFIELDS x y z intensity\nSIZE 8 8 8 8\nTYPE F F F F\nCOUNT 1 1 1 1\n"
        f"WIDTH {len(rows)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(rows)}\n"
        "DATA ascii\n"
    )
    # 17 significant digits: every float64 comes back bit for bit
    path.write_text(head + "\n".join(" ".join(f"{v:.17g}" for v in r) for r in rows) + "\n")


def _write_binary_ply(path: Path, cloud: PointCloud, kind: str = "double") -> None:
    """x y z and intensity as ``kind`` (``float`` or ``double``), ring as int."""
    assert cloud.intensity is not None and cloud.ring is not None
    t = "<f8" if kind == "double" else "<f4"
    arr = np.zeros(len(cloud), dtype=[("x", t), ("y", t), ("z", t), ("intensity", t),
                                      ("ring", "<i4")])
    for k, name in enumerate("xyz"):
        arr[name] = cloud.xyz[:, k]
    arr["intensity"], arr["ring"] = cloud.intensity, cloud.ring
    head = (
        "ply\nformat binary_little_endian 1.0\ncomment written by hand\n"
        f"element vertex {len(arr)}\n"
        + "".join(f"property {kind} {n}\n" for n in ("x", "y", "z", "intensity"))
        + "property int ring\nend_header\n"
    )
    path.write_bytes(head.encode("ascii") + arr.tobytes())


def _write_kitti_bin(path: Path, cloud: PointCloud) -> None:
    assert cloud.intensity is not None
    np.column_stack([cloud.xyz, cloud.intensity]).astype("<f4").tofile(path)


def _random_cloud(rng: np.random.Generator, n: int = 300) -> PointCloud:
    return PointCloud(rng.uniform(-20, 20, (n, 3)), rng.uniform(0, 1, n),
                      rng.integers(0, 64, n))


def _example_folder(tmp_path: Path, seed: int, kind: str = "scan-image"
                    ) -> tuple[Path, dict[str, Any], list[PointCloud], np.ndarray]:
    """The README's ``kind`` example as a folder: its dataset.yaml verbatim and, for each
    cloud and image it names, a random cloud (``.pcd`` ascii float64, ``.ply`` binary
    float32, ``.bin``) and one random grey image of the camera's size. Returns the folder,
    the parsed file, the clouds in its order and the image."""
    text = _readme_example(kind)
    doc = yaml.safe_load(text)
    ds = tmp_path / kind
    (ds / "clouds").mkdir(parents=True)
    (ds / "images").mkdir()
    (ds / "dataset.yaml").write_text(text)
    rng = np.random.default_rng(seed)
    cam = doc["cameras"][0] if kind == "scan-image" else doc["camera"]
    grey = rng.integers(0, 256, (cam["height"], cam["width"]), dtype=np.uint8)
    writers = {".pcd": _write_ascii_pcd, ".ply": lambda p, c: _write_binary_ply(p, c, "float"),
               ".bin": _write_kitti_bin}
    clouds = []
    for entry in doc["frames"] if kind == "scan-image" else doc["views"]:
        clouds.append(_random_cloud(rng))
        writers[Path(entry["cloud"]).suffix](ds / entry["cloud"], clouds[-1])
        for name in entry["images"] if kind == "scan-image" else [entry["image"]]:
            assert cv2.imwrite(str(ds / name), grey)
    return ds, doc, clouds, grey


def test_the_readme_example_reads_as_written(tmp_path: Path) -> None:
    ds, doc, clouds, grey = _example_folder(tmp_path, 7)
    cam = doc["cameras"][0]

    obs = load_dataset(ds).observations
    assert len(obs.frames) == 3 and obs.rig_frame == "cam0" and obs.lidar_frame == "lidar"
    (c0,) = obs.cameras
    assert np.array_equal(c0.K, np.array(cam["K"])) and (c0.width, c0.height) == (1920, 1080)
    assert np.array_equal(camera_to_dict(c0)["dist"], cam["dist"])
    assert obs.nominal is not None and np.array_equal(obs.nominal, np.array(doc["nominal"]))
    f100, f200, f300 = (fr.cloud for fr in obs.frames)
    assert np.array_equal(f100.xyz, clouds[0].xyz)
    assert np.array_equal(f100.intensity, clouds[0].intensity)
    # float32 files: the values as stored
    assert np.array_equal(f200.xyz, clouds[1].xyz.astype(np.float32).astype(np.float64))
    assert np.array_equal(f200.ring, clouds[1].ring)
    assert np.array_equal(f300.xyz, clouds[2].xyz.astype(np.float32).astype(np.float64))
    assert np.array_equal(f300.intensity, clouds[2].intensity.astype(np.float32))
    assert [fr.cloud.stamp for fr in obs.frames] == [f["stamp"] for f in doc["frames"]]
    assert np.array_equal(obs.frames[0].images[0].pixels, grey)
    assert obs.frames[1].images[0].pixels.shape == grey.shape  # JPEG: lossy, same size
    # the readers' options
    assert len(load_dataset(ds, {"frames": "1:3"}).observations.frames) == 2
    none = load_dataset(ds, {"intensity_field": ""}).observations
    assert all(fr.cloud.intensity is None for fr in none.frames)
    # Frames are chosen before any file is read: the first and last of three, spread, and
    # the middle one's files never opened
    (ds / "clouds/000200.ply").unlink()
    two = load_dataset(ds, {"max_frames": 2}).observations
    assert [fr.cloud.stamp for fr in two.frames] == [doc["frames"][0]["stamp"],
                                                      doc["frames"][2]["stamp"]]
    assert two.frames_report == ("using 2 of 3 frames, spread over the recording (chosen by "
                                 "the frames / max_frames options)")
    assert getattr(obs, "frames_report", "") is None
    with pytest.raises(InputFormatError, match=r"000200\.ply: cannot read"):
        load_dataset(ds)
    with pytest.raises(InputFormatError, match=r"frame\(s\) 0 selected more than once"):
        load_dataset(ds, {"frames": "0,0"})


def _edited(ds: Path, edit: Any) -> None:
    doc = yaml.safe_load((ds / "dataset.yaml").read_text())
    edit(doc)
    (ds / "dataset.yaml").write_text(yaml.safe_dump(doc))


def test_own_files_refused_by_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ds, _, _, _ = _example_folder(tmp_path, 8)
    assert len(load_dataset(ds).observations.frames) == 3

    _edited(ds, lambda d: d["frames"][0]["images"].append("images/000100.png"))
    with pytest.raises(InputFormatError, match=r"one file per camera \(1\)"):
        load_dataset(ds)
    _edited(ds, lambda d: d["frames"][0].update(images=["images/000100.png"], stamp="noon"))
    with pytest.raises(InputFormatError, match="stamp 'noon' is not a number"):
        load_dataset(ds)
    _edited(ds, lambda d: d["frames"][0].update(stamp=1.0, cloud="clouds/000100.xyz"))
    with pytest.raises(InputFormatError, match=r"not a point-cloud file .*\.pcd, \.ply, \.bin"):
        load_dataset(ds)
    with pytest.raises(InputFormatError, match="reflectance only"):
        read_cloud(ds / "clouds/000300.bin", intensity_field="reflectivity")
    with pytest.raises(InputFormatError, match="no field 'reflectivity' for the reflectivity"):
        read_cloud(ds / "clouds/000200.ply", intensity_field="reflectivity")
    # A folder of clouds and images without the file: the error says what to write.
    bare = tmp_path / "bare"
    bare.mkdir()
    _write_ascii_pcd(bare / "000100.pcd", _random_cloud(np.random.default_rng(1)))
    with pytest.raises(InputFormatError, match=r"write a dataset.yaml beside them \(README"):
        load_dataset(bare)
    # From the command line: one line, exit code 1, nothing written.
    out = tmp_path / "r.yaml"
    assert main(["calibrate", "mi", str(ds), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "000100.xyz" in err and not out.exists()


def test_a_simulated_garage_as_own_files_calibrates(tmp_path: Path) -> None:
    """The garage of the method tests written as a user would (PLY clouds, PNG images, a
    hand-made dataset.yaml): read back bit for bit, and `camlidar calibrate mi` on it ends
    within the bounds the method's own garage test holds."""
    sim = simulate_spinning_lidar(1, scene="garage", n_scans=6, width=414, height=125)
    src = sim.observations
    ds = tmp_path / "garage"
    (ds / "lidar").mkdir(parents=True)
    (ds / "cam").mkdir()
    frames = []
    for k, fr in enumerate(src.frames):
        _write_binary_ply(ds / f"lidar/{k:06d}.ply", fr.cloud)
        (img,) = fr.images
        assert cv2.imwrite(str(ds / f"cam/{k:06d}.png"), img.pixels)
        frames.append({"cloud": f"lidar/{k:06d}.ply", "images": [f"cam/{k:06d}.png"],
                       "stamp": float(fr.cloud.stamp), "label": fr.label})
    assert src.nominal is not None
    doc = {"camlidar_dataset": 1, "kind": "scan-image",
           "cameras": [camera_to_dict(c) for c in src.cameras],
           "T_cam_rig": [np.eye(4).tolist()], "lidar_frame": src.lidar_frame,
           "nominal": src.nominal.tolist(), "frames": frames}
    (ds / "dataset.yaml").write_text(yaml.safe_dump(doc))

    back = load_dataset(ds).observations
    for a, b in zip(back.frames, src.frames, strict=True):
        assert np.array_equal(a.cloud.xyz, b.cloud.xyz)
        assert np.array_equal(a.cloud.intensity, b.cloud.intensity)
        assert np.array_equal(a.cloud.ring, b.cloud.ring)
        assert np.array_equal(a.images[0].pixels, b.images[0].pixels)
    assert back.cameras == src.cameras

    out = tmp_path / "r.yaml"
    assert main(["calibrate", "mi", str(ds), "-o", str(out)]) == 0
    res = load_result(out).primary
    T_true = sim.truth.primary.T
    d = se3.se3_log(res.T @ se3.inverse(T_true))
    start = se3.se3_log(src.nominal @ se3.inverse(T_true))
    assert np.linalg.norm(start[:3]) > 0.04  # the nominal starts about 5 cm / 2 deg away
    assert np.degrees(np.linalg.norm(d[3:])) < 0.2 and np.linalg.norm(d[:3]) < 0.02, d


def test_the_readme_board_example_reads_as_written(tmp_path: Path) -> None:
    ds, doc, (cloud,), grey = _example_folder(tmp_path, 9, "board-scan")
    obs = load_dataset(ds).observations
    (view,) = obs.views
    assert np.array_equal(view.cloud.xyz, cloud.xyz.astype(np.float32).astype(np.float64))
    assert view.cloud.stamp == 1700000000.10
    assert np.array_equal(view.image.pixels, grey)
    assert (obs.board.cols, obs.board.rows, obs.board.square) == (7, 5, 0.1)
    assert np.array_equal(obs.camera.K, np.array(doc["camera"]["K"]))
    # a stamp that is not a number is refused by name, as a scan-image frame's is
    doc["views"][0]["stamp"] = "noon"
    (ds / "dataset.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(InputFormatError, match=r"view 0: stamp 'noon' is not a number"):
        load_dataset(ds)
