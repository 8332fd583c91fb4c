"""A strict reader of OpenSim storage (.sto) files, following the rules of OpenSim's
STOFileAdapter / DelimFileAdapter and TimeSeriesTable, and prints JSON.

Usage: python read_sto.py FILE
Rules checked (a violation exits non-zero naming it):
- header lines up to a line `endheader`; every header line after the first (the name) is
  `key=value`; `version` is present; `nRows` and `nColumns`, when present, equal the data
  rows and the labels (time included);
- the line after `endheader` holds the tab-separated column labels, the first is `time`,
  no label is empty or repeated;
- every data line has as many tab-separated fields as there are labels, each a number
  (NaN allowed except for time);
- time is strictly increasing (TimeSeriesTable's rule for its independent column).
Prints {"name", "header": {key: value}, "labels": [...], "rows": n, "columns": {label:
[values, null for NaN]}}.
"""
import json
import math
import sys


def fail(msg):
    print(f"invalid .sto: {msg}", file=sys.stderr)
    sys.exit(1)


def main(path):
    with open(path, "r", encoding="utf-8") as f:
        lines = f.read().split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    try:
        end = next(i for i, line in enumerate(lines) if line.strip() == "endheader")
    except StopIteration:
        fail("no endheader line")
    name = lines[0].strip() if end > 0 else ""
    header = {}
    for n, line in enumerate(lines[1:end], start=2):
        if "=" not in line:
            fail(f"header line {n} is not key=value: {line!r}")
        k, v = line.split("=", 1)
        header[k.strip()] = v.strip()
    if "version" not in header:
        fail("header has no version")
    if end + 1 >= len(lines):
        fail("no column labels after endheader")
    labels = lines[end + 1].split("\t")
    if labels[0] != "time":
        fail(f"first column label is {labels[0]!r}, not 'time'")
    if any(not l for l in labels) or len(set(labels)) != len(labels):
        fail("empty or repeated column label")
    data = lines[end + 2:]
    columns = {l: [] for l in labels}
    last_t = None
    for n, line in enumerate(data, start=end + 3):
        fields = line.split("\t")
        if len(fields) != len(labels):
            fail(f"line {n} has {len(fields)} fields, the labels {len(labels)}")
        for l, x in zip(labels, fields):
            try:
                v = float(x)
            except ValueError:
                fail(f"line {n}, column {l}: {x!r} is not a number")
            columns[l].append(None if math.isnan(v) else v)
        t = columns["time"][-1]
        if t is None:
            fail(f"line {n}: time is NaN")
        if last_t is not None and not t > last_t:
            fail(f"line {n}: time {t} does not increase (previous {last_t})")
        last_t = t
    if "nRows" in header and int(header["nRows"]) != len(data):
        fail(f"nRows={header['nRows']} but {len(data)} data lines")
    if "nColumns" in header and int(header["nColumns"]) != len(labels):
        fail(f"nColumns={header['nColumns']} but {len(labels)} labels")
    print(json.dumps({"name": name, "header": header, "labels": labels, "rows": len(data),
                      "columns": columns}))


if __name__ == "__main__":
    main(sys.argv[1])
