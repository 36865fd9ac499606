"""PCD (ascii, binary, binary_compressed/LZF) and PLY readers; the scan-image dataset kind."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.lib.recfunctions import repack_fields

from camlidar.data.scan_image import ScanImageFrame, ScanImageObservations
from camlidar.data.sensors import Image, PointCloud
from camlidar.errors import InputFormatError
from camlidar.geometry.camera import PinholeCamera
from camlidar.io.dataset import load_dataset, write_dataset
from camlidar.io.lzf import lzf_decompress
from camlidar.io.pcd import read_pcd
from camlidar.io.ply import read_ply


def lzf_compress(data: bytes) -> bytes:
    """Greedy LZF encoder (test helper): back-references of 3..264 bytes, else literals."""
    out = bytearray()
    lit = bytearray()
    i = 0

    def flush() -> None:
        while lit:
            chunk = lit[:32]
            out.append(len(chunk) - 1)
            out.extend(chunk)
            del lit[:32]

    while i < len(data):
        best_len, best_off = 0, 0
        for j in range(max(0, i - 8191), i):
            n = 0
            while i + n < len(data) and n < 264 and data[j + n] == data[i + n]:
                n += 1
            if n > best_len:
                best_len, best_off = n, i - j
        if best_len >= 3:
            flush()
            L = best_len - 2
            off = best_off - 1
            if L < 7:
                out.append((L << 5) | (off >> 8))
            else:
                out.append((7 << 5) | (off >> 8))
                out.append(L - 7)
            out.append(off & 255)
            i += best_len
        else:
            lit.append(data[i])
            i += 1
    flush()
    return bytes(out)


def _points(n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    xyz = rng.normal(size=(n, 3)).astype(np.float32)
    xyz[5:15] = xyz[0]  # repeats: the compressor emits back-references
    inten = rng.uniform(0, 1, n).astype(np.float32)
    return xyz, inten


HEADER = (
    "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
    "WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {mode}\n"
)


def test_lzf_handmade_stream() -> None:
    stream = bytes([2]) + b"abc" + bytes([7 << 5, 0, 2]) + bytes([0]) + b"z"
    assert lzf_decompress(stream, 13) == b"abcabcabcabcz"
    with pytest.raises(InputFormatError, match="corrupt"):
        lzf_decompress(bytes([7 << 5, 0, 40]), 9)  # reference before the start
    with pytest.raises(InputFormatError, match="corrupt"):
        lzf_decompress(stream, 20)  # shorter than announced


@pytest.mark.parametrize("mode", ["ascii", "binary", "binary_compressed"])
def test_pcd_modes(tmp_path: Path, mode: str) -> None:
    xyz, inten = _points()
    n = len(xyz)
    head = HEADER.format(n=n, mode=mode).encode()
    if mode == "ascii":
        body = "".join(
            f"{a!r} {b!r} {c!r} {d!r}\n"
            for (a, b, c), d in zip(xyz.tolist(), inten.tolist(), strict=False)
        ).encode()
    elif mode == "binary":
        body = np.c_[xyz, inten].astype("<f4").tobytes()
    else:
        cols = b"".join(
            np.ascontiguousarray(v, dtype="<f4").tobytes()
            for v in (xyz[:, 0], xyz[:, 1], xyz[:, 2], inten)
        )
        comp = lzf_compress(cols)
        assert len(comp) < len(cols)
        body = np.array([len(comp), len(cols)], dtype="<u4").tobytes() + comp
    p = tmp_path / "c.pcd"
    p.write_bytes(head + body)
    cloud = read_pcd(p)
    assert np.array_equal(cloud.xyz, xyz.astype(np.float64))
    assert np.array_equal(cloud.intensity, inten.astype(np.float64))


def test_pcd_point_time_conventions(tmp_path: Path) -> None:
    """Ouster-style uint32 ns offsets, Velodyne-style float32 s offsets and absolute float64
    seconds all become absolute seconds, offsets counted from the stamp."""
    n = 3
    a = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("t", "<u4"),
                           ("time", "<f4"), ("timestamp", "<f8")])
    a["x"] = [1.0, 2.0, 3.0]
    a["t"] = [0, 5_000_000, 10_000_000]
    a["time"] = [0.0, 0.005, 0.01]
    a["timestamp"] = 1.7e9 + np.array([0.0, 0.005, 0.01])
    stamp = 1.7e9 - 0.5

    def write(fields: tuple[str, ...]) -> Path:
        arr = repack_fields(a[list(fields)])  # the chosen fields packed, in order
        sizes = {"x": 4, "y": 4, "z": 4, "t": 4, "time": 4, "timestamp": 8}
        types = {"t": "U"}
        head = (f"VERSION 0.7\nFIELDS {' '.join(fields)}\n"
                f"SIZE {' '.join(str(sizes[f]) for f in fields)}\n"
                f"TYPE {' '.join(types.get(f, 'F') for f in fields)}\n"
                f"COUNT {' '.join('1' for _ in fields)}\nWIDTH {n}\nHEIGHT 1\n"
                f"POINTS {n}\nDATA binary\n")
        p = tmp_path / f"{fields[-1]}.pcd"
        p.write_bytes(head.encode() + arr.tobytes())
        return p

    ouster = write(("x", "y", "z", "t"))
    np.testing.assert_allclose(read_pcd(ouster, stamp=stamp).time,
                               stamp + np.array([0.0, 5e-3, 1e-2]), rtol=0, atol=1e-6)
    np.testing.assert_allclose(read_pcd(ouster, stamp=stamp, point_time="absolute").time,
                               [0.0, 5e-3, 1e-2], rtol=0, atol=1e-12)
    velodyne = write(("x", "y", "z", "time"))
    np.testing.assert_allclose(read_pcd(velodyne, stamp=stamp).time,
                               stamp + a["time"].astype(np.float64), rtol=0, atol=1e-6)
    hesai = write(("x", "y", "z", "timestamp"))
    assert np.array_equal(read_pcd(hesai, stamp=stamp).time, a["timestamp"])
    with pytest.raises(InputFormatError, match="point_time: expected"):
        read_pcd(hesai, point_time="later")  # type: ignore[arg-type]


def test_pcd_corrupt(tmp_path: Path) -> None:
    xyz, inten = _points()
    p = tmp_path / "c.pcd"
    head = HEADER.format(n=len(xyz), mode="binary").encode()
    p.write_bytes(head + np.c_[xyz, inten].astype("<f4").tobytes()[:-5])
    with pytest.raises(InputFormatError, match="truncated"):
        read_pcd(p)
    head = HEADER.format(n=len(xyz), mode="binary_compressed").encode()
    p.write_bytes(head + np.array([10, len(xyz) * 16], dtype="<u4").tobytes() + b"\xff" * 10)
    with pytest.raises(InputFormatError, match="LZF"):
        read_pcd(p)
    p.write_bytes(b"\x89PNG garbage without header lines")
    with pytest.raises(InputFormatError):
        read_pcd(p)
    p.write_bytes(
        HEADER.format(n=1, mode="ascii").replace("x y z", "a b c").encode() + b"1 2 3 4\n"
    )
    with pytest.raises(InputFormatError, match="x, y, z"):
        read_pcd(p)


def test_ply_ascii_and_binary(tmp_path: Path) -> None:
    xyz, inten = _points(6)
    head = (
        "ply\nformat {fmt} 1.0\nelement vertex 6\nproperty float x\nproperty float y\n"
        "property float z\nproperty float intensity\nelement face 0\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    p = tmp_path / "c.ply"
    p.write_bytes(
        head.format(fmt="ascii").encode()
        + "".join(
            f"{a!r} {b!r} {c!r} {d!r}\n"
            for (a, b, c), d in zip(xyz.tolist(), inten.tolist(), strict=False)
        ).encode()
    )
    c1 = read_ply(p)
    p.write_bytes(
        head.format(fmt="binary_big_endian").encode() + np.c_[xyz, inten].astype(">f4").tobytes()
    )
    c2 = read_ply(p)
    for c in (c1, c2):
        assert np.array_equal(c.xyz, xyz.astype(np.float64))
        assert np.array_equal(c.intensity, inten.astype(np.float64))
    p.write_bytes(b"not a ply")
    with pytest.raises(InputFormatError, match="magic"):
        read_ply(p)
    p.write_bytes(head.format(fmt="binary_little_endian").encode() + b"\x00" * 7)
    with pytest.raises(InputFormatError, match="truncated"):
        read_ply(p)


def test_scan_image_dataset_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    cams = (
        PinholeCamera.from_fov(32, 24, 60.0, "cam0"),
        PinholeCamera.from_fov(32, 24, 60.0, "cam1"),
    )
    T1 = np.eye(4)
    T1[0, 3] = -0.5
    cloud = PointCloud(
        rng.normal(size=(50, 3)),
        rng.uniform(0, 1, 50),
        np.arange(50) % 4,
        np.linspace(0, 0.1, 50),
        1.5,
        "lidar",
    )
    imgs = tuple(Image(rng.integers(0, 255, (24, 32), dtype=np.uint8), t, c.frame)
                 for c, t in zip(cams, (1.55, 1.58), strict=True))
    obs = ScanImageObservations(
        cams, (np.eye(4), T1), (ScanImageFrame(cloud, imgs, "a"),), "lidar", np.eye(4), "test"
    )
    write_dataset("scan-image", obs, tmp_path / "ds")
    back = load_dataset(tmp_path / "ds").observations
    assert np.array_equal(back.frames[0].cloud.xyz, cloud.xyz)
    assert np.array_equal(back.frames[0].cloud.ring, cloud.ring)
    # absolute times below the stamp, and each image's own stamp, come back as written
    assert np.array_equal(back.frames[0].cloud.time, cloud.time)
    assert [im.stamp for im in back.frames[0].images] == [1.55, 1.58]
    assert np.array_equal(back.frames[0].images[1].pixels, imgs[1].pixels)
    assert np.array_equal(back.T_cam_rig[1], T1) and back.cameras[1] == cams[1]
    one = load_dataset(tmp_path / "ds", {"cameras": "1"}).observations
    assert one.rig_frame == "cam1" and np.allclose(one.nominal, T1)
    assert len(obs.laser_views()) == 2
    # The reflectivity from a named field (an Ouster cloud has intensity and reflectivity),
    # or none
    ringed = load_dataset(tmp_path / "ds", {"intensity_field": "ring"}).observations
    assert np.array_equal(ringed.frames[0].cloud.intensity, cloud.ring.astype(float))
    assert load_dataset(tmp_path / "ds", {"intensity_field": ""}).observations.frames[
        0].cloud.intensity is None
    with pytest.raises(InputFormatError, match="no field 'reflectivity' for the reflectivity"):
        load_dataset(tmp_path / "ds", {"intensity_field": "reflectivity"})
