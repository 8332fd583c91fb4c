"""A client of the Foxglove WebSocket protocol, written with the `websockets` package, next to
a client of the gaitcast dashboard websocket; prints a JSON summary of what both received in
the same window. It offers the subprotocols `foxglove.sdk.v1` (the name the foxglove SDK 0.30
server negotiates) and `foxglove.websocket.v1` (the same protocol's older name).

Usage: python foxglove_client.py FOXGLOVE_URL DASHBOARD_WS_URL SECONDS

Foxglove side: reads serverInfo and advertise, subscribes to every advertised channel, then
counts the binary MessageData messages (opcode 1: u32 subscription id, u64 log time ns,
payload) per topic for SECONDS. Dashboard side: collects the `frames` messages.
Prints {"server_info", "channels": {topic: {"encoding", "schema_name", "units"}},
"counts": {topic: n}, "seconds", "spans": {topic: {first/last log time ns and seq}}, "foxglove": {topic: {seq: message}} (every 10th frame),
"dashboard": {seq: frame} (every 10th frame), "health": last /health message}.
"""
import asyncio
import json
import re
import struct
import sys
import time

from websockets.asyncio.client import connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
SEQ = re.compile(rb'"seq":(\d+)')


async def foxglove_side(url, seconds, out):
    async with connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        assert ws.subprotocol in SUBPROTOCOLS, f"server chose {ws.subprotocol!r}"
        out["subprotocol"] = ws.subprotocol
        channels = {}
        deadline = time.monotonic() + 5.0
        # serverInfo, then advertise (one or more); stop when advertised channels stop coming.
        while time.monotonic() < deadline:
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=1.0 if channels else 5.0)
            except asyncio.TimeoutError:
                break
            if isinstance(raw, bytes):
                continue
            msg = json.loads(raw)
            if msg.get("op") == "serverInfo":
                out["server_info"] = msg
            elif msg.get("op") == "advertise":
                for ch in msg["channels"]:
                    channels[ch["id"]] = ch
                if len(channels) >= 9:
                    break
        subs = []
        for sub_id, (ch_id, ch) in enumerate(sorted(channels.items())):
            subs.append({"id": sub_id, "channelId": ch_id})
            schema = json.loads(ch["schema"]) if ch.get("schema") else {}
            props = schema.get("properties", {})
            out["channels"][ch["topic"]] = {
                "encoding": ch["encoding"],
                "schema_name": ch.get("schemaName"),
                "schema_encoding": ch.get("schemaEncoding"),
                "units": {k: v.get("unit") for k, v in props.items() if isinstance(v, dict)},
            }
        topic_of = {s["id"]: channels[s["channelId"]]["topic"] for s in subs}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        start = time.monotonic()
        counts = {t: 0 for t in topic_of.values()}
        # Per topic: first and last log time (ns) and seq, to tell the publishing rate and
        # lost frames apart from this client's own reading speed.
        spans = {}
        while True:
            left = seconds - (time.monotonic() - start)
            if left <= 0:
                break
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=left)
            except asyncio.TimeoutError:
                break
            if not isinstance(raw, bytes) or raw[0] != 0x01:
                continue
            sub_id, log_time_ns = struct.unpack_from("<IQ", raw, 1)
            topic = topic_of[sub_id]
            counts[topic] += 1
            payload = raw[13:]
            if topic == "/health":
                out["health"] = json.loads(payload)
                continue
            m = SEQ.search(payload)
            seq = int(m.group(1)) if m else -1
            span = spans.setdefault(topic, {"first_ns": log_time_ns, "first_seq": seq})
            span["last_ns"], span["last_seq"] = log_time_ns, seq
            if seq % 10 == 0 and topic != "/events":
                out["foxglove"].setdefault(topic, {})[str(seq)] = json.loads(payload)
        out["counts"] = counts
        out["spans"] = spans
        out["seconds"] = time.monotonic() - start


async def dashboard_side(url, seconds, out):
    async with connect(url, max_size=None) as ws:
        start = time.monotonic()
        while time.monotonic() - start < seconds + 6.0:
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except asyncio.TimeoutError:
                continue
            msg = json.loads(raw)
            if msg.get("type") == "frames":
                for f in msg["frames"]:
                    if f["seq"] % 10 == 0:
                        out["dashboard"][str(f["seq"])] = f


async def main(fox_url, dash_url, seconds):
    out = {"server_info": None, "channels": {}, "counts": {}, "seconds": 0.0,
           "foxglove": {}, "dashboard": {}, "health": None}
    await asyncio.gather(foxglove_side(fox_url, seconds, out),
                         dashboard_side(dash_url, seconds, out))
    print(json.dumps(out))


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1], sys.argv[2], float(sys.argv[3])))
