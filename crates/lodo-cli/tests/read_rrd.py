"""Summarise a Rerun recording (.rrd) as JSON on stdout, read with the Rerun SDK (`rerun-sdk` from PyPI).

Used by tests/viewer.rs: for each entity, whether it is static, its rows and, per component column, the
number of instances in each row (None where the row does not set it) and, for columns of fewer than 5,000
numbers in all, their values. The `frame` timeline's values are listed too.

    python3 read_rrd.py run.rrd
"""

import json
import sys

import rerun.experimental as rrx


def flatten(value):
    """The numbers (or strings) in a nested list, in order."""
    if isinstance(value, (list, tuple)):
        for v in value:
            yield from flatten(v)
    elif value is not None:
        yield value


def main(path):
    summary = {}
    for chunk in rrx.RrdReader(path).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        entity = summary.setdefault(
            chunk.entity_path, {"static": chunk.is_static, "rows": 0, "frame": [], "components": {}}
        )
        entity["rows"] += chunk.num_rows
        if "frame" in batch.schema.names:
            entity["frame"] += batch.column("frame").to_pylist()
        for name in batch.schema.names:
            if ":" not in name:  # row ids and timelines
                continue
            rows = batch.column(name).to_pylist()
            column = entity["components"].setdefault(name, {"counts": [], "values": []})
            column["counts"] += [None if r is None else len(r) if isinstance(r, list) else 1 for r in rows]
            column["values"] += [list(flatten(r)) for r in rows]
    for entity in summary.values():
        for column in entity["components"].values():
            if sum(len(v) for v in column["values"]) >= 5000:
                column["values"] = None
    json.dump(summary, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
