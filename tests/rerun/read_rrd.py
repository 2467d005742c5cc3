"""Reads an .rrd with the stock Rerun SDK and prints, as JSON, every entity path of its
recording and, for the entities given, their scalar values on the sim_time timeline (seconds),
in time order.

usage: read_rrd.py FILE.rrd ENTITY...
"""
import json
import sys

from rerun.experimental import RrdReader

path, wanted = sys.argv[1], sys.argv[2:]
reader = RrdReader(path)
entities = set()
series = {e: [] for e in wanted}
for chunk in reader.store(store=reader.recordings()[0]).stream():
    entities.add(chunk.entity_path)
    if chunk.entity_path.lstrip("/") not in wanted and chunk.entity_path not in wanted:
        continue
    batch = chunk.to_record_batch()
    names = batch.schema.names
    scalar = [n for n in names if n.endswith("scalars")]
    if "sim_time" not in names or not scalar:
        continue
    times = batch.column(names.index("sim_time")).cast("int64").to_pylist()
    values = batch.column(names.index(scalar[0])).to_pylist()
    key = chunk.entity_path.lstrip("/")
    series[key].extend((t / 1e9, v[0]) for t, v in zip(times, values))
print(json.dumps({
    "entities": sorted(e.lstrip("/") for e in entities),
    "blueprints": len(reader.blueprints()),
    "series": {k: sorted(v) for k, v in series.items()},
}))
