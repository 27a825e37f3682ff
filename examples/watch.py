#!/usr/bin/env python3
"""Print the flagged agents of a running cotrack network, tick by tick.

Reads the run's JSON telemetry (`cotrack/<run>/telemetry`, schema in docs/src/watching.md) with the
eclipse-zenoh package, as the run's CLI identity: the state file that `cotrack up` or
`cotrack deploy up` wrote names the run, its router and the CLI's credential file.

    python3 -m venv .venv && .venv/bin/pip install eclipse-zenoh==1.10.2
    .venv/bin/python examples/watch.py            # until ctrl-c
    .venv/bin/python examples/watch.py --ticks 20 # 20 ticks, then exit

A run started with --tls needs the certificate too; this example speaks plain TCP with the
user name and password (a run started with --open needs neither).
"""

import argparse
import json
import os
import sys
import tempfile
import time

import zenoh


def state_file():
    return os.environ.get("COTRACK_STATE") or os.path.join(tempfile.gettempdir(), "cotrack-up.json")


def config_for(endpoints, credentials):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    # The run's routers in order: cut off from one, the session goes to another.
    conf.insert_json5("connect/endpoints", json.dumps(endpoints))
    # Explicit endpoints only: no multicast scouting, no gossip (the router enforces access).
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    if credentials:
        with open(credentials) as f:
            cred = json.load(f)
        if cred.get("tls"):
            sys.exit(f"{credentials}: this run uses TLS, which this example does not set up")
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(cred["user"]))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(cred["password"]))
    return conf


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=0, help="exit after this many ticks (0: run until ctrl-c)")
    parser.add_argument("--run", help="run id (default: from the state file)")
    parser.add_argument("--connect", action="append", help="a router endpoint of the run, e.g. tcp/127.0.0.1:7447, repeatable (default: the run's routers, from the state file)")
    parser.add_argument("--credentials", help="the run's secrets/cli.json (default: from the state file)")
    parser.add_argument("--timeout", type=float, default=30.0, help="give up after this many seconds without telemetry")
    parser.add_argument("--validate", action="store_true", help="check each message against examples/telemetry.schema.json (needs the jsonschema package) and that ticks come one by one, none missing")
    args = parser.parse_args()
    state = {}
    if not (args.run and args.connect):
        path = state_file()
        try:
            with open(path) as f:
                state = json.load(f)
        except OSError as e:
            sys.exit(f"no running network: cannot read {path} ({e.strerror}); start one with cotrack up, or pass --run and --connect")
    run = args.run or state["run"]
    endpoints = args.connect or state["endpoints"]
    credentials = args.credentials or state.get("credentials")
    key = f"cotrack/{run}/telemetry"
    validator = None
    if args.validate:
        import jsonschema

        with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "telemetry.schema.json")) as f:
            schema = json.load(f)
        validator = jsonschema.Draft202012Validator(schema)
    previous = None
    seen = 0
    last = time.monotonic()
    with zenoh.open(config_for(endpoints, credentials)) as session:
        subscriber = session.declare_subscriber(key)
        print(f"watching {key} on {', '.join(endpoints)}", flush=True)
        while args.ticks == 0 or seen < args.ticks:
            sample = subscriber.try_recv()
            if sample is None:
                if time.monotonic() - last > args.timeout:
                    sys.exit(f"no telemetry on {key} for {args.timeout} s (is the network up? is this its CLI credential?)")
                time.sleep(0.02)
                continue
            last = time.monotonic()
            tick = json.loads(sample.payload.to_bytes())
            if validator is not None:
                errors = sorted(validator.iter_errors(tick), key=str)
                if errors:
                    sys.exit(f"tick {tick.get('tick')}: not the documented schema: {errors[0].message} at {list(errors[0].absolute_path)}")
                if tick["run"] != run:
                    sys.exit(f"a message of run {tick['run']} on {key}")
                if previous is not None and tick["tick"] != previous + 1:
                    sys.exit(f"tick {tick['tick']} after tick {previous}: a tick missing or repeated")
                previous = tick["tick"]
            msee = tick["running_msee_pos"]
            msee = "-" if msee is None else f"{msee:.4f}"
            print(f"tick {tick['tick']:5d}  flagged {tick['flagged']}  attacked {tick['attacked']}  running MSEE {msee} m²", flush=True)
            seen += 1
    if validator is not None:
        print(f"{seen} ticks, one message each, all valid against the schema", flush=True)


if __name__ == "__main__":
    main()
