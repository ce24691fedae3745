#!/usr/bin/env python3
"""Writes a copy of a rig calibration (OpenCV FileStorage YAML) with the camera resampled to WxH.

    scale_calib.py IN.yml OUT.yml WxH

The camera's focal lengths scale by W / camera_width, the principal point moves with the pixel
grid (pixel centres at integers) and is re-centred vertically when the aspect ratio changes; the
distortion (in normalised coordinates), the projector and the pose are unchanged. This gives the
same scene at another resolution, for tests that must be small or benchmarks that must be large.
"""
import re
import sys


def fail(msg):
    print(f"scale_calib: {msg}", file=sys.stderr)
    sys.exit(2)


def main():
    if len(sys.argv) != 4:
        fail("usage: scale_calib.py IN.yml OUT.yml WxH")
    src, dst, size = sys.argv[1:]
    m = re.fullmatch(r"(\d+)x(\d+)", size)
    if not m or int(m.group(1)) < 8 or int(m.group(2)) < 8:
        fail(f"size '{size}': expected WxH, each at least 8")
    w, h = int(m.group(1)), int(m.group(2))
    try:
        text = open(src).read()
    except OSError as e:
        fail(f"{src}: cannot read ({e.strerror})")
    def node_int(name):
        mm = re.search(rf"^{name}:\s*(\d+)\s*$", text, re.M)
        if not mm:
            fail(f"{src}: no integer node '{name}'")
        return int(mm.group(1))
    w0, h0 = node_int("camera_width"), node_int("camera_height")
    mm = re.search(r"(camera_matrix:.*?data:\s*\[)(.*?)(\])", text, re.S)
    if not mm:
        fail(f"{src}: no camera_matrix data")
    try:
        k = [float(v) for v in mm.group(2).replace("\n", " ").split(",")]
    except ValueError:
        fail(f"{src}: camera_matrix data is not numeric")
    if len(k) != 9:
        fail(f"{src}: camera_matrix has {len(k)} values, expected 9")
    s = w / w0
    k[0] *= s
    k[4] *= s
    k[2] = (k[2] + 0.5) * s - 0.5
    k[5] = (k[5] + 0.5) * s - 0.5 + (h - h0 * s) / 2
    out = text[:mm.start(2)] + ", ".join(repr(v) for v in k) + text[mm.end(2):]
    out = re.sub(r"^camera_width:\s*\d+", f"camera_width: {w}", out, flags=re.M)
    out = re.sub(r"^camera_height:\s*\d+", f"camera_height: {h}", out, flags=re.M)
    try:
        open(dst, "w").write(out)
    except OSError as e:
        fail(f"{dst}: cannot write ({e.strerror})")


if __name__ == "__main__":
    main()
