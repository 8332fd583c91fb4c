"""Resolves gaitcast's Lab Streaming Layer streams with pylsl and pulls them, next to a client
of the gaitcast dashboard websocket; prints a JSON summary of what both received.

Usage: python lsl_inlet.py DASHBOARD_WS_URL SECONDS

LSL side: resolves the streams of type Gait (two expected, within 15 s), reads each one's
name, nominal rate and channel labels/units from its XML description, pulls samples for
SECONDS. Dashboard side (a thread): collects the `frames` messages meanwhile.
Prints {"streams": {name: {"nominal_srate", "channel_count", "labels", "units", "count",
"samples": {seq: {label: value}} (every 10th frame), "stamp_minus_frame_s": [...]}},
"dashboard": {seq: frame} (every 10th frame), "lsl_minus_unix_s"}.
"""
import asyncio
import json
import math
import sys
import threading
import time

import pylsl
from websockets.asyncio.client import connect


def channels_of(info):
    labels, units = [], []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty():
        labels.append(ch.child_value("label"))
        units.append(ch.child_value("unit"))
        ch = ch.next_sibling()
    return labels, units


def dashboard(url, seconds, out, ready):
    async def run():
        async with connect(url, max_size=None) as ws:
            ready.set()
            start = time.monotonic()
            while time.monotonic() - start < seconds:
                try:
                    raw = await asyncio.wait_for(ws.recv(), timeout=1.0)
                except asyncio.TimeoutError:
                    continue
                msg = json.loads(raw)
                if msg.get("type") == "frames":
                    for f in msg["frames"]:
                        if f["seq"] % 10 == 0:
                            out[str(f["seq"])] = f
    asyncio.run(run())


def main(dash_url, seconds):
    infos = []
    deadline = time.monotonic() + 15.0
    while len(infos) < 2 and time.monotonic() < deadline:
        infos = pylsl.resolve_byprop("type", "Gait", minimum=2, timeout=5.0)
    out = {"streams": {}, "dashboard": {}, "resolved": len(infos)}
    dash_frames = {}
    ready = threading.Event()
    t = threading.Thread(target=dashboard, args=(dash_url, seconds + 4.0, dash_frames, ready),
                         name="dashboard-client", daemon=True)
    t.start()
    ready.wait(10.0)
    inlets = []
    for info in infos:
        inlet = pylsl.StreamInlet(info, max_buflen=30)
        full = inlet.info(timeout=5.0)
        labels, units = channels_of(full)
        inlet.open_stream(timeout=5.0)
        inlets.append((full.name(), inlet))
        out["streams"][full.name()] = {
            "nominal_srate": full.nominal_srate(), "channel_count": full.channel_count(),
            "type": full.type(), "labels": labels, "units": units, "count": 0,
            "samples": {}, "stamp_minus_frame_s": [], "first_stamp": None, "last_stamp": None,
        }
    # Samples that arrived while the inlets opened are dropped: the window starts now.
    for _, inlet in inlets:
        inlet.flush()
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        for name, inlet in inlets:
            samples, stamps = inlet.pull_chunk(timeout=0.05, max_samples=512)
            s = out["streams"][name]
            s["count"] += len(samples)
            for sample, stamp in zip(samples, stamps):
                if s["first_stamp"] is None:
                    s["first_stamp"] = stamp
                s["last_stamp"] = stamp
                seq = int(sample[0])
                if seq % 10 == 0:
                    s["samples"][str(seq)] = {
                        l: (None if math.isnan(v) else v) for l, v in zip(s["labels"], sample)}
                    s["samples"][str(seq)]["_stamp"] = stamp
    out["lsl_minus_unix_s"] = pylsl.local_clock() - time.time()
    t.join(timeout=10.0)
    out["dashboard"] = dash_frames
    for s in out["streams"].values():
        for seq, sample in s["samples"].items():
            f = dash_frames.get(seq)
            if f is not None:
                s["stamp_minus_frame_s"].append(
                    sample["_stamp"] - (f["t_ms"] / 1000.0 + out["lsl_minus_unix_s"]))
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]))
