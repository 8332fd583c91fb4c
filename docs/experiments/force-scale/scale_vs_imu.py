"""Is a leg's force scale visible in its IMU? Per imported walking-pipino leg (a folder of
`gaitcast import`), from the samples.csv columns:

- force scale: the heel and toe p99 (counts) while walking (from the first to the last sample
  with |tibia_vel_dps| > 60), and the sum of their medians over the standing before it;
- IMU gait features over the same walking window: swing peaks per second (|vel| maxima above
  150 deg/s), the p99 of the sagittal rate (deg/s), the p1-p99 range of the tibia angle (deg).

Prints the Pearson correlation matrix over the legs given, then one row per leg.
Usage: python scale_vs_imu.py LEG_FOLDER... (numpy only; no prediction is read).
"""
import csv
import sys

import numpy as np

NAMES = ["stand_sum", "heel_p99", "toe_p99", "swings_per_s", "vel_p99", "ang_range"]


def leg_row(folder):
    rows = list(csv.reader(open(folder + "/samples.csv")))
    head = rows[0]
    a = np.array([[float(x) if x not in ("", "nan") else np.nan for x in r] for r in rows[1:]])
    c = {k: a[:, i] for i, k in enumerate(head)}
    leg = "left" if folder.rstrip("/").endswith("_L") else "right"
    heel, toe = c[f"{leg}_heel_counts"], c[f"{leg}_toe_counts"]
    vel, ang = c[f"{leg}_tibia_vel_dps"], c[f"{leg}_tibia_angle_deg"]
    moving = np.where(np.abs(vel) > 60)[0]
    if len(moving) == 0:
        return None
    a0, b0 = moving[0], moving[-1]
    stand = slice(0, max(a0 - 30, 1))
    v = vel[a0:b0]
    peaks = np.sum((v[1:-1] > v[:-2]) & (v[1:-1] >= v[2:]) & (v[1:-1] > 150))
    secs = (b0 - a0) / 100.0
    return [
        np.nanmedian(heel[stand]) + np.nanmedian(toe[stand]),
        np.nanpercentile(heel[a0:b0], 99),
        np.nanpercentile(toe[a0:b0], 99),
        peaks / secs,
        np.nanpercentile(v, 99),
        np.nanpercentile(ang[a0:b0], 99) - np.nanpercentile(ang[a0:b0], 1),
    ]


def main(folders):
    legs = [(f.rstrip("/").split("/")[-1], leg_row(f)) for f in folders]
    legs = [(n, r) for n, r in legs if r is not None]
    m = np.array([r for _, r in legs])
    print(f"{len(legs)} legs; Pearson r:")
    print(" " * 13 + " ".join(f"{n[:6]:>6}" for n in NAMES))
    for i, n in enumerate(NAMES):
        print(f"{n:<12} " + " ".join(f"{np.corrcoef(m[:, i], m[:, j])[0, 1]:6.2f}" for j in range(len(NAMES))))
    for n, r in legs:
        print(n, " ".join(f"{x:7.1f}" for x in r))


if __name__ == "__main__":
    main(sys.argv[1:])
