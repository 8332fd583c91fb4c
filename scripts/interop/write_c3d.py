"""Writes a lab-style C3D file with the `c3d` package from PyPI (not gaitcast's writer), then
reads it back with the same package and prints JSON, for the C3D import test.

Usage: python write_c3d.py OUT.c3d
The file: integer data (POINT:SCALE 0.01, so 16-bit stored values), 2 markers (points the
importer must skip), frames at 50 Hz, analog channels at 100 Hz (2 samples per frame), labels
with spaces as lab software writes them, per-channel ANALOG:SCALE and ANALOG:OFFSET and an
ANALOG:GEN_SCALE of 0.5, one channel the import map does not use. 6 s of a synthetic gait
pattern (stride 1.1 s): a shank gyro, an accelerometer, heel and toe insole cells.
Prints {"labels", "analog_rate", "point_rate", "frames", "values": {label: [real values]}}
where the values are what the `c3d` reader returns with the file's scale and offset applied.
"""
import json
import math
import sys

import numpy as np

import c3d

POINT_RATE = 50.0
ANALOG_RATE = 100.0
PER_FRAME = 2
SECONDS = 6.0
GEN_SCALE = 0.5
# label, per-channel scale (x GEN_SCALE = unit per count), offset (counts), signal(t)
STRIDE_S = 1.1


def heel(t):
    p = (t % STRIDE_S) / STRIDE_S
    return 900.0 * math.sin(math.pi * p / 0.35) if p < 0.35 else 0.0


def toe(t):
    p = (t % STRIDE_S) / STRIDE_S
    return 700.0 * math.sin(math.pi * (p - 0.2) / 0.4) if 0.2 <= p < 0.6 else 0.0


CHANNELS = [
    ("Shank Gyro X", 0.2, 0, lambda t: 15.0 * math.sin(2 * math.pi * t / STRIDE_S + 1.0)),
    ("Shank Gyro Y", 0.2, 0, lambda t: 8.0 * math.cos(2 * math.pi * t / STRIDE_S)),
    ("Shank Gyro Z", 0.2, 0, lambda t: 250.0 * math.sin(2 * math.pi * t / STRIDE_S)),
    ("Shank Acc X", 0.004, 0, lambda t: 9.81 + 1.5 * math.cos(2 * math.pi * t / STRIDE_S)),
    ("Shank Acc Y", 0.004, 0, lambda t: 3.0 * math.sin(2 * math.pi * t / STRIDE_S)),
    ("Shank Acc Z", 0.004, 0, lambda t: 0.4 * math.sin(4 * math.pi * t / STRIDE_S)),
    ("Insole Heel", 2.0, -100, heel),
    ("Insole Toe", 2.0, -100, toe),
    ("EMG TA", 0.0002, 7, lambda t: 0.3 * math.sin(2 * math.pi * 40.0 * t)),
]


def main(path):
    labels = [c[0] for c in CHANNELS]
    scales = [c[1] for c in CHANNELS]
    offsets = [c[2] for c in CHANNELS]
    w = c3d.Writer(point_rate=POINT_RATE, analog_rate=ANALOG_RATE, point_scale=0.01)
    w.set_analog_labels(labels)
    w.set_analog_scales(scales)
    w.set_analog_offsets(offsets)
    w.set_analog_general_scale(GEN_SCALE)
    w.set_point_labels(["LKNE", "LANK"])
    frames = int(SECONDS * POINT_RATE)
    for f in range(frames):
        points = np.zeros((2, 5), dtype=np.float64)
        points[:, 0] = [100.0 + f, 120.0]
        points[:, 1] = [250.0, 255.0 - f * 0.1]
        points[:, 2] = [500.0, 90.0]
        analog = np.zeros((len(CHANNELS), PER_FRAME), dtype=np.float64)
        for s in range(PER_FRAME):
            t = (f * PER_FRAME + s) / ANALOG_RATE
            for i, (_, _, _, signal) in enumerate(CHANNELS):
                analog[i, s] = signal(t)
        w.add_frames([(points, analog)])
    with open(path, "wb") as h:
        w.write(h)

    values = {label: [] for label in labels}
    with open(path, "rb") as h:
        r = c3d.Reader(h)
        for _, _points, analog in r.read_frames():
            for i, label in enumerate(labels):
                values[label].extend(float(v) for v in analog[i])
        out = {
            "labels": [s.strip() for s in r.analog_labels],
            "analog_rate": float(r.analog_rate),
            "point_rate": float(r.point_rate),
            "frames": int(r.frame_count),
            "values": values,
        }
    # The stored values are 16-bit: the read-back differs from the signal by less than one
    # count (scale x GEN_SCALE), or the file does not hold what this script meant.
    for i, (label, scale, _, signal) in enumerate(CHANNELS):
        step = scale * GEN_SCALE
        for k, v in enumerate(values[label]):
            want = signal(k / ANALOG_RATE)
            if abs(v - want) > step * 1.01:
                sys.exit(f"{label}[{k}]: read {v}, wrote {want} (step {step})")
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1])
