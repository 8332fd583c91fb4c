"""Reads a C3D file with `ezc3d` from PyPI (a second independent reader, C++ underneath) and
prints JSON in the same shape as read_c3d.py.

Usage: python read_c3d_ezc3d.py FILE
Prints {"point_rate", "analog_rate", "frames", "frame_count", "labels", "units", "scales",
"gen_scale", "analog": {label: [values, null for NaN]}, "events": [{"label", "context",
"time_s"}], "subject", "gaitcast": {param: value}, "warnings": []}. ezc3d applies the
file's scale and offset to the analog values.
"""
import json
import math
import sys

import ezc3d


def value(params, group, name):
    g = params.get(group)
    if g is None or name not in g:
        return None
    return g[name]["value"]


def strings(params, group, name):
    v = value(params, group, name)
    return None if v is None else [s.strip() for s in v]


def scalar(v):
    v = list(v) if hasattr(v, "__len__") and not isinstance(v, str) else [v]
    x = float(v[0])
    return None if math.isnan(x) else x


def main(path):
    c = ezc3d.c3d(path)
    p = c["parameters"]
    labels = strings(p, "ANALOG", "LABELS")
    analogs = c["data"]["analogs"]  # (1, channels, samples)
    columns = {}
    for i, label in enumerate(labels):
        columns[label] = [None if math.isnan(v) else float(v) for v in analogs[0, i, :]]
    events = []
    k = 1
    while True:
        suffix = "" if k == 1 else str(k)
        ev_labels = strings(p, "EVENT", "LABELS" + suffix)
        if ev_labels is None:
            break
        contexts = strings(p, "EVENT", "CONTEXTS" + suffix)
        times = value(p, "EVENT", "TIMES" + suffix)  # (2, n): minutes, seconds
        for i, (lab, ctx) in enumerate(zip(ev_labels, contexts)):
            events.append({"label": lab, "context": ctx,
                           "time_s": 60.0 * float(times[0][i]) + float(times[1][i])})
        k += 1
    gaitcast = {}
    for name, entry in p.get("GAITCAST", {}).items():
        if name == "__METADATA__":
            continue
        v = entry["value"]
        if isinstance(v, list) and v and isinstance(v[0], str):
            gaitcast[name] = v[0].strip()
        else:
            gaitcast[name] = scalar(v)
    gen_scale = scalar(value(p, "ANALOG", "GEN_SCALE"))
    out = {
        "point_rate": scalar(value(p, "POINT", "RATE")),
        "analog_rate": scalar(value(p, "ANALOG", "RATE")),
        "frames": int(analogs.shape[2]),
        "frame_count": int(c["header"]["points"]["last_frame"]
                           - c["header"]["points"]["first_frame"] + 1),
        "labels": labels,
        "units": strings(p, "ANALOG", "UNITS"),
        "scales": [float(s) for s in value(p, "ANALOG", "SCALE")],
        "gen_scale": gen_scale,
        "analog": columns,
        "events": events,
        "subject": strings(p, "SUBJECTS", "NAMES"),
        "gaitcast": gaitcast,
        "warnings": [],
    }
    # numpy scalars (float32 rates, int16 parameters) as plain numbers
    print(json.dumps(out, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


if __name__ == "__main__":
    main(sys.argv[1])
