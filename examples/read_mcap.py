#!/usr/bin/env python3
"""Read a cotrack recording (an MCAP file from `--record`) with the Python `mcap` package.

    python3 -m venv .venv && .venv/bin/pip install mcap zstandard
    .venv/bin/python examples/read_mcap.py results/case4.mcap

prints, for each run in the file, the ticks at which agents were flagged and the MSEE curve
(the running mean of the squared position error, m^2). Options:

    --run alg2          only this run
    --every 20          one MSEE line every 20 ticks (default 10)
    --check ticks.csv   compare every recorded agent tick with a results directory's ticks.csv,
                        to the bit; exit 1 on the first difference
    --validate          check every message against its schema: the cotrack.* channels against
                        the JSON Schema the file carries (needs `jsonschema`), the scenes against
                        Foxglove's published SceneUpdate (needs `foxglove-schemas-protobuf`)

Every channel is JSON but the wire's (`--record-wire`: raw postcard bytes, counted here per
key and decoded by `cotrack wire FILE`); docs/src/recordings.md lists the channels and fields.
"""

import argparse
import csv
import datetime
import json
import sys

from mcap.reader import make_reader


def read(path, only_run=None):
    """{run: {"setup": {...}, "agents": [...], "metrics": [...], "truth": [...], ...}}, in file order."""
    runs = {}
    schemas = {}
    scenes = []
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            run = channel.metadata.get("run")
            if run is None or (only_run is not None and run != only_run):
                continue
            if "key" in channel.metadata:
                # The run's wire (--record-wire): raw postcard bytes; `cotrack wire` decodes them.
                wire = runs.setdefault(run, {}).setdefault("wire", {})
                wire[channel.metadata["key"]] = wire.get(channel.metadata["key"], 0) + 1
                continue
            try:
                body = json.loads(message.data)
            except ValueError as e:
                raise SystemExit(f"{path}: the message on {channel.topic} at {message.log_time} ns is not JSON: {e}")
            kind = channel.topic.rsplit("/", 1)[-1]
            schemas[schema.name] = json.loads(schema.data) if schema.data else None
            if schema.name == "foxglove.SceneUpdate":
                scenes.append(body)
                continue
            entry = runs.setdefault(run, {})
            if kind == "setup":
                entry["setup"] = body
            else:
                entry.setdefault(kind, []).append((message.log_time, body))
    return runs, schemas, scenes


def report(runs, every):
    for run, entry in runs.items():
        setup = entry.get("setup", {})
        print(f"{run}: {setup.get('algorithm')} on seed {setup.get('seed')}, {len(setup.get('positions', []))} agents")
        # Consecutive ticks that flag the same agents print as one line.
        spans = []
        for _, ticks in entry.get("agents", []):
            flagged = [row["agent"] for row in ticks["agents"] if row["flagged"]]
            if not flagged:
                continue
            if spans and spans[-1][2] == flagged and spans[-1][1] == ticks["tick"] - 1:
                spans[-1][1] = ticks["tick"]
            else:
                spans.append([ticks["tick"], ticks["tick"], flagged])
        if spans:
            print("  flagged agents per tick:")
            for first, last, agents in spans:
                ticks = f"{first}" if first == last else f"{first}-{last}"
                print(f"    ticks {ticks:>9}: {agents}")
        else:
            print("  nobody flagged")
        print("  tick  MSEE pos (m^2)")
        metrics = entry.get("metrics", [])
        for n, (_, m) in enumerate(metrics):
            if m["tick"] % every == 0 or n == len(metrics) - 1:
                msee = m["msee_pos"]
                print(f"  {m['tick']:4}  {'-' if msee is None else f'{msee:.6g}'}")
        wire = entry.get("wire")
        if wire:
            print(f"  wire: {sum(wire.values())} messages on {len(wire)} keys (cotrack wire FILE decodes them)")


def optional(text):
    return None if text == "" else float(text)


def same(a, b):
    """Equal to the bit, NaN aside (a recording writes null where ticks.csv is empty)."""
    return a is None and b is None or (a is not None and b is not None and float(a).hex() == float(b).hex())


def check(runs, ticks_csv):
    """Every recorded agent tick equals its row in ticks.csv; the truth gives err_pos exactly."""
    rows = {}
    with open(ticks_csv, newline="") as f:
        for row in csv.DictReader(f):
            rows[(row["run"], int(row["tick"]), row["agent"])] = row
    checked = 0
    for run, entry in runs.items():
        truth = {t["tick"]: t["state"] for _, t in entry.get("truth", [])}
        for _, ticks in entry.get("agents", []):
            k = ticks["tick"]
            for rec in ticks["agents"]:
                agent = "" if rec["agent"] is None else str(rec["agent"])
                row = rows.pop((run, k, agent), None)
                where = f"{run} tick {k} agent {agent or '-'}"
                if row is None:
                    raise SystemExit(f"{where}: in the recording, not in {ticks_csv}")
                estimate = rec["estimate"] or [None] * 6
                for name, value in zip(["x", "y", "z", "vx", "vy", "vz"], estimate):
                    if not same(value, optional(row[name])):
                        raise SystemExit(f"{where}: {name} {value!r} recorded, {row[name]!r} in ticks.csv")
                for name in ["err_pos", "err_full", "statistic", "threshold"]:
                    if not same(rec[name], optional(row[name])):
                        raise SystemExit(f"{where}: {name} {rec[name]!r} recorded, {row[name]!r} in ticks.csv")
                for name in ["flagged", "attacked", "byzantine", "reacquired"]:
                    if int(rec[name]) != int(row[name]):
                        raise SystemExit(f"{where}: {name} {rec[name]} recorded, {row[name]} in ticks.csv")
                if " ".join(map(str, rec["suspects"])) != row["suspects"] or (rec["gap"] or "") != row["gap"]:
                    raise SystemExit(f"{where}: suspects or gap differ from ticks.csv")
                if rec["estimate"] is not None:
                    d = [e - t for e, t in zip(rec["estimate"][:3], truth[k][:3])]
                    if not same(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], rec["err_pos"]):
                        raise SystemExit(f"{where}: err_pos does not follow from the recorded truth")
                checked += 1
    if rows:
        run, tick, agent = next(iter(rows))
        raise SystemExit(f"{len(rows)} rows of {ticks_csv} are not in the recording, first: {run} tick {tick} agent {agent}")
    print(f"checked {checked} agent ticks against {ticks_csv}: equal to the bit")


def validate(runs, schemas, scenes):
    import jsonschema
    from google.protobuf import json_format
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    count = 0
    for run, entry in runs.items():
        for kind, messages in entry.items():
            if kind == "wire":
                continue
            messages = [(0, messages)] if kind == "setup" else messages
            name = {"setup": "cotrack.Setup", "inputs": "cotrack.Inputs", "truth": "cotrack.Truth",
                    "agents": "cotrack.AgentTicks", "metrics": "cotrack.Metrics"}[kind]
            for _, body in messages:
                jsonschema.validate(body, schemas[name])
                count += 1

    def as_protobuf_json(value, key=None):
        # Foxglove writes times as {sec, nsec}; protobuf's JSON form of a Timestamp is an RFC 3339
        # string, of a Duration seconds with an `s`.
        if isinstance(value, dict) and set(value) == {"sec", "nsec"}:
            if key == "timestamp":
                at = datetime.datetime.fromtimestamp(value["sec"], datetime.timezone.utc)
                return at.strftime("%Y-%m-%dT%H:%M:%S") + f".{value['nsec']:09d}Z"
            return f"{value['sec']}.{value['nsec']:09d}s"
        if isinstance(value, dict):
            return {k: as_protobuf_json(v, k) for k, v in value.items()}
        if isinstance(value, list):
            return [as_protobuf_json(v) for v in value]
        return value

    for scene in scenes:
        # Unknown fields and wrong types raise: the scene is a SceneUpdate as Foxglove defines it.
        json_format.ParseDict(as_protobuf_json(scene), SceneUpdate())
        count += 1
    print(f"validated {count} messages ({len(scenes)} scenes as foxglove.SceneUpdate)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recording")
    parser.add_argument("--run")
    parser.add_argument("--every", type=int, default=10)
    parser.add_argument("--check", metavar="TICKS_CSV")
    parser.add_argument("--validate", action="store_true")
    args = parser.parse_args()
    runs, schemas, scenes = read(args.recording, args.run)
    if not runs:
        raise SystemExit(f"{args.recording}: no cotrack run in it")
    if args.check:
        check(runs, args.check)
    if args.validate:
        validate(runs, schemas, scenes)
    if not args.check and not args.validate:
        report(runs, max(1, args.every))


if __name__ == "__main__":
    sys.exit(main())
