#!/usr/bin/env python3
"""Play a CSV of timestamped ranges into a running cotrack network, as each agent's sensor.

Each row `agent,tick,t_s,range_m[,sigma_m]` is one reading: agent `agent`'s range, measured
`t_s` seconds after the run's tick 1 begins. It is published on `cotrack/<run>/range/<agent>`
as the JSON `{"t": <Unix seconds>, "range_m": ..., "sigma_m": ...}` (examples/range.schema.json)
at the moment it was measured, with the credential of that agent's sensor (`sensor-<i>.json`,
beside the run's other credentials). `cotrack sim --export-ranges` writes such a CSV.

    python3 -m venv .venv && .venv/bin/pip install eclipse-zenoh==1.10.2
    cotrack up --scenario scenarios/default.toml --external-measurements
    cotrack sim --scenario scenarios/default.toml --export-ranges ranges.csv
    .venv/bin/python examples/sensor.py ranges.csv
    .venv/bin/python examples/sensor.py ranges.csv --drop 0.1 --late 0.05 --jitter-ms 5

Readings for ticks already past when it starts are skipped (counted as such). It prints what
it did as JSON: readings sent (the late among them counted again in `late`), dropped, past. The clocks are
assumed synchronised: a reading is stamped with the run's clock, `start + t_s`.
"""

import argparse
import csv
import json
import os
import random
import sys
import tempfile
import time

import zenoh


def state_file():
    return os.environ.get("COTRACK_STATE") or os.path.join(tempfile.gettempdir(), "cotrack-up.json")


def config_for(endpoints, credential):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps(endpoints))
    # Explicit endpoints only: no multicast scouting, no gossip.
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    if credential:
        with open(credential) as f:
            cred = json.load(f)
        if cred.get("tls"):
            sys.exit(f"{credential}: this run uses TLS, which this example does not set up")
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(cred["user"]))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(cred["password"]))
    return conf


def running_network(endpoints, run_dir, how_to_start):
    """The routers' endpoints, the run's directory and its deployment: as given, or from the
    state file of `cotrack up`."""
    if not (endpoints and run_dir):
        path = state_file()
        try:
            with open(path) as f:
                state = json.load(f)
        except OSError as e:
            sys.exit(f"no running network: cannot read {path} ({e.strerror}); start one with {how_to_start}, or pass --run-dir and --connect")
        endpoints = endpoints or state["endpoints"]
        run_dir = run_dir or state["dir"]
    with open(os.path.join(run_dir, "deployment.json")) as f:
        return endpoints, run_dir, json.load(f)


def read_ranges(path, agents):
    rows = []
    with open(path, newline="") as f:
        for line, row in enumerate(csv.DictReader(f), start=2):
            try:
                agent = int(row["agent"])
                reading = (float(row["t_s"]), agent, int(row["tick"]), float(row["range_m"]))
                sigma = row.get("sigma_m")
                rows.append(reading + ((float(sigma) if sigma not in (None, "") else None),))
            except (KeyError, ValueError) as e:
                sys.exit(f"{path}:{line}: not a reading (agent,tick,t_s,range_m[,sigma_m]): {e}")
    return sorted(r for r in rows if agents is None or r[1] in agents)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ranges", help="CSV of readings: agent,tick,t_s,range_m[,sigma_m]")
    parser.add_argument("--run-dir", help="the run's directory, holding deployment.json and secrets/ (default: from the state file of cotrack up)")
    parser.add_argument("--connect", action="append", help="a router endpoint, e.g. tcp/127.0.0.1:7447, repeatable (default: from the state file)")
    parser.add_argument("--agents", help="comma-separated agent ids to play (default: every agent in the CSV)")
    parser.add_argument("--jitter-ms", type=float, default=0.0, help="delay each reading by a uniform 0..JITTER ms (its stamp stays)")
    parser.add_argument("--drop", type=float, default=0.0, help="probability that a reading is never sent")
    parser.add_argument("--late", type=float, default=0.0, help="probability that a reading is sent two ticks after it was measured (the agent drops it as late)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the jitter, drops and late readings")
    parser.add_argument("--open", action="store_true", help="the run has no access control (cotrack up --open): connect without credentials")
    args = parser.parse_args()

    endpoints, run_dir, deployment = running_network(args.connect, args.run_dir, "cotrack up")
    start = deployment.get("sensor_start_unix_s")
    if start is None:
        sys.exit(f"{run_dir}: this run takes its ranges from the target-sim; start it with external measurements")
    run, dt = deployment["run"], deployment["config"]["dt"]
    agents = None if args.agents is None else {int(a) for a in args.agents.split(",")}
    readings = read_ranges(args.ranges, agents)
    rng = random.Random(args.seed)
    counts = {"sent": 0, "dropped": 0, "late": 0, "past": 0}

    sessions, publishers = {}, {}
    ids = sorted({r[1] for r in readings})
    try:
        for i in ids:
            credential = None if args.open else os.path.join(run_dir, "secrets", f"sensor-{i}.json")
            sessions[i] = zenoh.open(config_for(endpoints, credential))
            publishers[i] = sessions[i].declare_publisher(f"cotrack/{run}/range/{i}")
        # Each reading's send time: its stamp, plus jitter, or two ticks more when late.
        schedule = []
        for t_s, agent, tick, range_m, sigma in readings:
            if rng.random() < args.drop:
                counts["dropped"] += 1
                continue
            delay = rng.uniform(0.0, args.jitter_ms / 1000.0)
            late = rng.random() < args.late
            if late:
                delay += 2.0 * dt
            schedule.append((start + t_s + delay, start + t_s, agent, range_m, sigma, late))
        schedule.sort()
        # Counted as sent (and late) only when sent: readings of ticks already past are not.
        for send_at, stamp, agent, range_m, sigma, late in schedule:
            wait = send_at - time.time()
            if wait < -dt:
                counts["past"] += 1
                continue
            if late:
                counts["late"] += 1
            if wait > 0:
                time.sleep(wait)
            body = {"t": stamp, "range_m": range_m}
            if sigma is not None:
                body["sigma_m"] = sigma
            publishers[agent].put(json.dumps(body))
            counts["sent"] += 1
    except KeyboardInterrupt:
        pass
    finally:
        for s in sessions.values():
            s.close()
    print(json.dumps(counts), flush=True)


if __name__ == "__main__":
    main()
