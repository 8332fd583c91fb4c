"""Reads an MCAP file with the MCAP project's Python reader and prints a JSON summary.

Usage: python read_mcap.py FILE
Reads the data section record by record (NonSeekingReader, in file order: log_time_order
would sort, i.e. collect everything first, and a cut file then yields nothing), so a file cut
by a crash (no summary, no footer) is read up to its last complete chunk, as MCAP promises. Prints
{"topics": {topic: count}, "units": {topic: {field: unit}}, "events": [...],
 "last": {topic: message}, "metadata": [names], "error": null | text}.
"""
import json
import sys

from mcap.reader import NonSeekingReader


def main(path):
    out = {"topics": {}, "units": {}, "events": [], "last": {}, "metadata": [], "error": None}
    with open(path, "rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                topic = channel.topic
                out["topics"][topic] = out["topics"].get(topic, 0) + 1
                data = json.loads(message.data)
                if topic not in out["units"] and schema is not None:
                    props = json.loads(schema.data).get("properties", {})
                    out["units"][topic] = {k: v.get("unit") for k, v in props.items()}
                if topic == "/events":
                    out["events"].append(data)
                out["last"][topic] = data
        except Exception as e:  # the end of a cut file: report, keep what was read
            out["error"] = f"{type(e).__name__}: {e}"
    with open(path, "rb") as f:
        try:
            for record in NonSeekingReader(f).iter_metadata():
                out["metadata"].append(record.name)
        except Exception as e:
            out["metadata_error"] = f"{type(e).__name__}: {e}"
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1])
