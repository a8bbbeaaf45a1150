"""Run the peer KISS-ICP (PyPI `kiss-icp`, its default configuration) on one KITTI-layout sequence and write
its trajectory in the KITTI pose format (camera frame of frame 0), like `lodo odometry`.

    python3 kiss_icp_kitti.py --kitti DIR --sequence 10 --out poses/10.txt [--correct-kitti-scan]

Scans are read here, straight from `sequences/XX/velodyne/*.bin` (float32 x, y, z, reflectance); KISS-ICP gets
x, y, z as float64 and no per-point timestamps (as its own KITTI loader does, so no deskewing).
`--correct-kitti-scan` applies KISS-ICP's own vertical-angle correction for real KITTI scans (its KITTI loader
always does; simulated scans need none). KISS-ICP's poses are LiDAR-frame; they become camera-frame poses with
the sequence's calibration `Tr`: T_cam = Tr · T_lidar · Tr⁻¹. Run by `cargo xtask compare` and the demo.
"""

import argparse
import os
import sys
import time

import numpy as np


def read_tr(calib_path):
    """The 4×4 `Tr` (cam_from_lidar) of a KITTI calib.txt."""
    with open(calib_path, encoding="utf-8") as f:
        for line in f:
            key, _, values = line.partition(":")
            if key.strip() == "Tr":
                v = np.array([float(x) for x in values.split()], dtype=np.float64)
                if v.size != 12:
                    sys.exit(f"{calib_path}: Tr has {v.size} values, expected 12")
                tr = np.eye(4)
                tr[:3, :4] = v.reshape(3, 4)
                return tr
    sys.exit(f"{calib_path}: no Tr line")


def read_scan(path):
    raw = np.fromfile(path, dtype=np.float32)
    if raw.size % 4 != 0:
        sys.exit(f"{path}: {raw.size * 4} bytes is not a whole number of 16-byte points")
    return raw.reshape(-1, 4)[:, :3].astype(np.float64)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kitti", required=True, help="dataset root (holds sequences/)")
    ap.add_argument("--sequence", required=True)
    ap.add_argument("--out", required=True, help="output trajectory (KITTI pose format, camera frame)")
    ap.add_argument("--correct-kitti-scan", action="store_true")
    ap.add_argument("--max-frames", type=int)
    args = ap.parse_args()
    started = time.perf_counter()

    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    seq_dir = os.path.join(args.kitti, "sequences", args.sequence)
    velo = os.path.join(seq_dir, "velodyne")
    try:
        scans = sorted(f for f in os.listdir(velo) if f.endswith(".bin"))
    except OSError as e:
        sys.exit(f"{velo}: {e}")
    if args.max_frames is not None:
        scans = scans[: args.max_frames]
    if not scans:
        sys.exit(f"{velo}: no .bin scans")
    tr = read_tr(os.path.join(seq_dir, "calib.txt"))
    correct = None
    if args.correct_kitti_scan:
        from kiss_icp.pybind import kiss_icp_pybind

        def correct(frame):
            return np.asarray(kiss_icp_pybind._correct_kitti_scan(kiss_icp_pybind._Vector3dVector(frame)))

    odometry = KissICP(load_config(None))
    poses = []
    read_s = register_s = 0.0
    for name in scans:
        t0 = time.perf_counter()
        points = read_scan(os.path.join(velo, name))
        if correct is not None:
            points = correct(points)
        t1 = time.perf_counter()
        odometry.register_frame(points, np.array([]))
        register_s += time.perf_counter() - t1
        read_s += t1 - t0
        poses.append(odometry.last_pose.copy())

    tr_inv = np.linalg.inv(tr)
    lidar0_inv = np.linalg.inv(poses[0])  # KISS-ICP starts at identity; keep frame 0 as the origin regardless
    out_dir = os.path.dirname(os.path.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    tmp = args.out + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        for world_from_lidar in poses:
            cam = tr @ (lidar0_inv @ world_from_lidar) @ tr_inv
            f.write(" ".join(f"{v:.9e}" for v in cam[:3, :4].ravel()) + "\n")
    os.replace(tmp, args.out)
    n = len(scans)
    wall_s = time.perf_counter() - started
    print(f"kiss-icp, sequence {args.sequence}: {n} frames")
    print(
        f"  speed: {n / wall_s:.1f} frames/s end to end ({n / max(register_s, 1e-9):.1f} frames/s registration only;"
        f" {read_s / n * 1e3:.1f} ms/frame reading)"
    )
    print(f"  trajectory: {args.out}")


if __name__ == "__main__":
    main()
