"""Reads a C3D file with the `c3d` package from PyPI (an independent reader) and prints JSON.

Usage: python read_c3d.py FILE
Prints {"point_rate", "analog_rate", "frames", "point_used", "analog_used", "labels",
"units", "descriptions", "scales", "offsets", "gen_scale", "analog": {label: [values, null
for NaN]}, "events": [{"label", "context", "time_s"}], "subject", "gaitcast": {param:
value}, "warnings": [...]}. Analog values are read with the file's scale and offset applied
(read_frames(analog_transform=True)).
"""
import json
import math
import sys
import warnings

import c3d


def strings(reader, key):
    p = reader.get(key)
    if p is None:
        return None
    if len(p.dimensions) <= 1:
        return [p.string_value.strip()]
    return [s.strip() for s in p.string_array]


def main(path):
    caught = []
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        with open(path, "rb") as f:
            r = c3d.Reader(f)
            labels = strings(r, "ANALOG:LABELS")
            columns = [[] for _ in labels]
            frames = 0
            for _, _points, analog in r.read_frames():
                frames += 1
                for i in range(len(labels)):
                    v = float(analog[i][0])
                    columns[i].append(None if math.isnan(v) else v)
            gen_scale, scales, offsets = r.get_analog_transform_parameters()
            events = []
            k = 1
            while True:
                suffix = "" if k == 1 else str(k)
                ev_labels = strings(r, "EVENT:LABELS" + suffix)
                if ev_labels is None:
                    break
                contexts = strings(r, "EVENT:CONTEXTS" + suffix)
                dims = r.get("EVENT:TIMES" + suffix).dimensions
                flat = list(r.get("EVENT:TIMES" + suffix).float_array.reshape(-1))
                # dims [2, n]: Fortran order, (minutes, seconds) pairs follow each other
                pairs = [(flat[2 * i], flat[2 * i + 1]) for i in range(dims[1])]
                for lab, ctx, (m, s) in zip(ev_labels, contexts, pairs):
                    events.append({"label": lab, "context": ctx, "time_s": 60.0 * m + s})
                k += 1
            group = r.get("GAITCAST")
            gaitcast = {}
            for name, p in group.param_items():
                if p.bytes_per_element == -1:
                    gaitcast[name] = p.string_value.strip()
                elif p.bytes_per_element == 4:
                    v = p.float_value
                    gaitcast[name] = None if math.isnan(v) else v
                else:
                    gaitcast[name] = p.int16_value
            out = {
                "point_rate": r.point_rate,
                "analog_rate": r.analog_rate,
                "frames": frames,
                "frame_count": r.frame_count,
                "point_used": r.point_used,
                "analog_used": r.analog_used,
                "labels": labels,
                "units": strings(r, "ANALOG:UNITS"),
                "descriptions": strings(r, "ANALOG:DESCRIPTIONS"),
                "scales": [float(s) for s in scales],
                "offsets": [int(o) for o in offsets],
                "gen_scale": float(gen_scale),
                "analog": dict(zip(labels, columns)),
                "events": events,
                "event_used": r.get("EVENT:USED").int16_value,
                "subject": strings(r, "SUBJECTS:NAMES"),
                "gaitcast": gaitcast,
            }
        caught = [str(x.message) for x in w]
    out["warnings"] = caught
    # numpy scalars (float32 rates, int16 parameters) as plain numbers
    print(json.dumps(out, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


if __name__ == "__main__":
    main(sys.argv[1])
