#!/usr/bin/env python3
"""Compares two point clouds of the same scan point by point (e.g. the native and the arm64 decode).

    compare_ply.py REFERENCE.ply CANDIDATE.ply [--count-tol 0.001] [--dz-tol 1e-3] [--dxyz-tol 1e-2]

Both files are binary little-endian PLYs whose vertex element starts with float x, y, z (mm, camera
frame). Points carry no pixel index, so a point is matched to the candidate point with the nearest
viewing ray (x/z, y/z): the rays of neighbouring pixels are one pixel pitch apart, and a point is
matched only when the rays agree to a tenth of that pitch. Passes when the point counts agree within
--count-tol (a fraction), at most that fraction of the points is unmatched, and every matched pair
agrees within --dz-tol in z and --dxyz-tol in 3D distance (mm). Prints one summary line; on failure
the line says which bound was broken, and the exit status is 1 (2 for unreadable input).
"""
import argparse
import math
import struct
import sys

TYPES = {
    "char": "b", "int8": "b", "uchar": "B", "uint8": "B", "short": "h", "int16": "h",
    "ushort": "H", "uint16": "H", "int": "i", "int32": "i", "uint": "I", "uint32": "I",
    "float": "f", "float32": "f", "double": "d", "float64": "d",
}


class PlyError(Exception):
    pass


def read_xyz(path):
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise PlyError(f"{path}: cannot read ({e.strerror})")
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise PlyError(f"{path}: not a PLY file (no 'ply' magic or no end_header)")
    header = data[:end].decode("ascii", "replace").splitlines()
    if "format binary_little_endian 1.0" not in header:
        raise PlyError(f"{path}: not a binary little-endian PLY")
    count, props, in_vertex, first = None, [], False, True
    for line in header:
        w = line.split()
        if not w:
            continue
        if w[0] == "element":
            if first and w[1] != "vertex":
                raise PlyError(f"{path}: the first element is '{w[1]}', not vertex")
            first = False
            in_vertex = w[1] == "vertex"
            if in_vertex:
                count = int(w[2])
        elif w[0] == "property" and in_vertex:
            if w[1] == "list" or w[1] not in TYPES:
                raise PlyError(f"{path}: vertex property '{line}' not supported")
            props.append((w[2], TYPES[w[1]]))
    if count is None:
        raise PlyError(f"{path}: no vertex element")
    if [p[0] for p in props[:3]] != ["x", "y", "z"] or any(p[1] != "f" for p in props[:3]):
        raise PlyError(f"{path}: the vertex element does not start with float x, y, z")
    fmt = "<" + "".join(p[1] for p in props)
    size = struct.calcsize(fmt)
    body = data[end + len(b"end_header\n"):]
    if len(body) < count * size:
        raise PlyError(f"{path}: truncated: {count} vertices need {count * size} bytes, "
                       f"{len(body)} present")
    pts = [v[:3] for v in struct.iter_unpack(fmt, body[:count * size])]
    for i, (x, y, z) in enumerate(pts):
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)) or z <= 0:
            raise PlyError(f"{path}: vertex {i} is not a finite point in front of the camera "
                           f"({x}, {y}, {z})")
    return pts


def pixel_pitch(pts):
    """Median ray step between consecutive points (consecutive pixels of a row, mostly)."""
    steps = []
    for (x0, y0, z0), (x1, y1, z1) in zip(pts, pts[1:]):
        d = math.hypot(x1 / z1 - x0 / z0, y1 / z1 - y0 / z0)
        if d > 0:
            steps.append(d)
    if not steps:
        return None
    steps.sort()
    return steps[len(steps) // 2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reference")
    ap.add_argument("candidate")
    ap.add_argument("--count-tol", type=float, default=0.001)
    ap.add_argument("--dz-tol", type=float, default=1e-3)
    ap.add_argument("--dxyz-tol", type=float, default=1e-2)
    a = ap.parse_args()
    try:
        ref, cand = read_xyz(a.reference), read_xyz(a.candidate)
    except (PlyError, ValueError) as e:
        print(f"compare_ply: {e}", file=sys.stderr)
        return 2
    if len(ref) < 100:
        print(f"compare_ply: {a.reference}: only {len(ref)} points, too few to compare",
              file=sys.stderr)
        return 2
    pitch = pixel_pitch(ref)
    if not pitch:
        print(f"compare_ply: {a.reference}: every point on one ray", file=sys.stderr)
        return 2
    cell = pitch
    grid = {}
    for j, (x, y, z) in enumerate(cand):
        grid.setdefault((math.floor(x / z / cell), math.floor(y / z / cell)), []).append(j)
    used = set()
    matched, max_dz, max_d, sum_dz = 0, 0.0, 0.0, 0.0
    for x, y, z in ref:
        u, v = x / z, y / z
        cu, cv = math.floor(u / cell), math.floor(v / cell)
        best, best_d = None, 0.1 * pitch
        for du in (-1, 0, 1):
            for dv in (-1, 0, 1):
                for j in grid.get((cu + du, cv + dv), ()):
                    X, Y, Z = cand[j]
                    d = math.hypot(X / Z - u, Y / Z - v)
                    if d <= best_d:
                        best, best_d = j, d
        if best is None or best in used:
            continue
        used.add(best)
        X, Y, Z = cand[best]
        dz = abs(Z - z)
        matched += 1
        sum_dz += dz
        max_dz = max(max_dz, dz)
        max_d = max(max_d, math.sqrt((X - x) ** 2 + (Y - y) ** 2 + dz * dz))
    n_ref, n_cand = len(ref), len(cand)
    count_dev = abs(n_cand - n_ref) / n_ref
    unmatched = 1.0 - matched / n_ref
    line = (f"points {n_ref} vs {n_cand} ({count_dev * 100:.3f}%), matched {matched} "
            f"({unmatched * 100:.3f}% unmatched), max |dz| {max_dz:.3g} mm, "
            f"mean |dz| {sum_dz / max(matched, 1):.3g} mm, max |dxyz| {max_d:.3g} mm")
    broken = []
    if count_dev > a.count_tol:
        broken.append(f"point count differs by more than {a.count_tol * 100:g}%")
    if unmatched > a.count_tol:
        broken.append(f"more than {a.count_tol * 100:g}% of the points unmatched")
    if max_dz >= a.dz_tol:
        broken.append(f"max |dz| not below {a.dz_tol:g} mm")
    if max_d >= a.dxyz_tol:
        broken.append(f"max |dxyz| not below {a.dxyz_tol:g} mm")
    if broken:
        print(f"compare_ply: FAIL: {line}: " + "; ".join(broken))
        return 1
    print(f"compare_ply: ok: {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
