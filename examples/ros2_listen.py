#!/usr/bin/env python3
"""Listen to a cotrack network's ROS 2 topics as a ROS 2 node on rmw_zenoh would, without ROS 2.

A network started with `--ros2` publishes, for every agent i, the ROS 2 topics
`/cotrack/agent_<i>/estimate` (geometry_msgs/msg/PoseWithCovarianceStamped) and `/diagnostics`
(diagnostic_msgs/msg/DiagnosticArray) on the zenoh keys rmw_zenoh uses, with rmw_zenoh's
liveliness tokens and attachments. This reads them with the credential `secrets/ros2.json`,
decodes each CDR payload with the `rosbags` package (an implementation independent of
cotrack's), and prints one JSON line per message; `--graph` prints the ROS 2 graph instead
(the liveliness tokens `ros2 node list` and `ros2 topic list` are made from).

    python3 -m venv .venv && .venv/bin/pip install eclipse-zenoh==1.10.2 rosbags==0.11.9
    cotrack up --scenario scenarios/default.toml --ros2
    .venv/bin/python examples/ros2_listen.py --seconds 5
    .venv/bin/python examples/ros2_listen.py --graph
"""

import argparse
import json
import os
import sys
import time

import zenoh
from rosbags.typesys import Stores, get_typestore

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import sensor  # noqa: E402  (the same state file and connection settings)

TYPES = {
    "geometry_msgs::msg::dds_::PoseWithCovarianceStamped_": "geometry_msgs/msg/PoseWithCovarianceStamped",
    "diagnostic_msgs::msg::dds_::DiagnosticArray_": "diagnostic_msgs/msg/DiagnosticArray",
}


def attachment(raw):
    """rmw_zenoh's attachment: i64 sequence, i64 source time (ns), GID length, GID."""
    if raw is None or len(raw) != 33 or raw[16] != 16:
        return None
    return {
        "sequence": int.from_bytes(raw[0:8], "little", signed=True),
        "source_unix_ns": int.from_bytes(raw[8:16], "little", signed=True),
        "gid": raw[17:].hex(),
    }


def decoded(store, key, payload):
    """The message of one sample on `<domain>/<topic>/<type>/<hash>`, as plain JSON values."""
    chunks = key.split("/")
    dds, type_hash = chunks[-2], chunks[-1]
    name = TYPES.get(dds)
    if name is None:
        return {"topic": "/" + "/".join(chunks[1:-2]), "type": dds, "undecoded": True}
    msg = store.deserialize_cdr(payload, name)
    out = {"topic": "/" + "/".join(chunks[1:-2]), "type": name, "type_hash": type_hash,
           "stamp": [msg.header.stamp.sec, msg.header.stamp.nanosec], "frame_id": msg.header.frame_id}
    if name.startswith("geometry_msgs"):
        p = msg.pose.pose.position
        q = msg.pose.pose.orientation
        out.update(position=[p.x, p.y, p.z], orientation=[q.x, q.y, q.z, q.w],
                   covariance=[float(c) for c in msg.pose.covariance])
    else:
        out["status"] = [{"level": int(s.level), "name": s.name, "message": s.message, "hardware_id": s.hardware_id,
                          "values": {kv.key: kv.value for kv in s.values}} for s in msg.status]
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", help="the run's directory, holding deployment.json and secrets/ (default: from the state file of cotrack up)")
    parser.add_argument("--connect", action="append", help="a router endpoint, e.g. tcp/127.0.0.1:7447, repeatable (default: from the state file)")
    parser.add_argument("--seconds", type=float, default=5.0, help="how long to listen")
    parser.add_argument("--output", help="write the JSON lines to this file instead of standard output")
    parser.add_argument("--graph", action="store_true", help="print the ROS 2 graph's liveliness tokens and exit")
    parser.add_argument("--open", action="store_true", help="the run has no access control (cotrack up --open): connect without credentials")
    args = parser.parse_args()

    endpoints, run_dir, deployment = sensor.running_network(args.connect, args.run_dir, "cotrack up --ros2")
    domain = deployment.get("ros2_domain")
    if domain is None:
        sys.exit(f"{run_dir}: this run publishes nothing for ROS 2; start it with --ros2")
    credential = None if args.open else os.path.join(run_dir, "secrets", "ros2.json")
    store = get_typestore(Stores.ROS2_JAZZY)

    with zenoh.open(sensor.config_for(endpoints, credential)) as session:
        if args.graph:
            for reply in session.liveliness().get(f"@ros2_lv/{domain}/**", timeout=5.0):
                if reply.ok is not None:
                    print(str(reply.ok.key_expr))
            return
        # The callback only keeps each sample: decoding in it would hold zenoh's threads.
        samples = []

        def on_sample(sample):
            raw = sample.attachment.to_bytes() if sample.attachment is not None else None
            samples.append((str(sample.key_expr), sample.payload.to_bytes(), raw))

        subscriber = session.declare_subscriber(f"{domain}/**", on_sample)
        time.sleep(args.seconds)
        subscriber.undeclare()
    out = open(args.output, "w") if args.output else sys.stdout
    for key, payload, raw in samples:
        try:
            line = decoded(store, key, payload)
        except Exception as e:  # a payload rosbags cannot decode is reported, not hidden
            line = {"key": key, "error": f"{type(e).__name__}: {e}"}
        line["key"] = key
        line["bytes"] = len(payload)
        line["attachment"] = attachment(raw)
        print(json.dumps(line), file=out)
    out.close()

if __name__ == "__main__":
    main()
