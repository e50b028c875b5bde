"""Summarise an .rrd file with the Rerun SDK's own reader: one JSON object on stdout,
{entity path: {component: {"rows": n, "static_rows": m}}} where n counts the rows logged on the
timelines that hold the component (not null) and m the static ones, so that the Rust test can
check what the recording holds.

Usage: python3 rrd_summary.py FILE.rrd
"""

import json
import sys

from rerun.experimental import RrdReader


def main(path: str) -> None:
    entities: dict[str, dict] = {}
    for chunk in RrdReader(path).store().stream():
        e = entities.setdefault(str(chunk.entity_path), {})
        batch = chunk.to_record_batch()
        for field, column in zip(batch.schema, batch.columns):
            meta = field.metadata or {}
            if meta.get(b"rerun:kind") != b"data":
                continue
            name = meta.get(b"rerun:component", field.name.encode()).decode()
            c = e.setdefault(name, {"rows": 0, "static_rows": 0})
            c["static_rows" if chunk.is_static else "rows"] += len(column) - column.null_count
    json.dump(entities, sys.stdout, indent=1, sort_keys=True)


if __name__ == "__main__":
    main(sys.argv[1])
