"""Checks what tests/live/client.mjs received from `helictl fly --live` against the flight's
trace.csv: the subprotocol, the six advertised channels with their JSON schemas, and every
received message equal, value for value and bit for bit, to the trace's row at its
timestamp; the rows streamed one in `every` of the trace's, and summary.json's counters.

    python3 check.py RECEIVED.json FLIGHT_DIR
    python3 check.py --rig RECEIVED.json RIG_LOG_DIR

With --rig, the stream of `helictl rig serve --live` against its rig.csv: the true state,
the voltages held and the rig's status of every received sample, bit for bit.
"""

import csv
import json
import math
import struct
import sys

CHANNELS = {
    "/helictl/state": ("helictl.State", ["theta", "psi", "theta_dot", "psi_dot"]),
    "/helictl/reference": ("helictl.Reference", ["theta_d", "psi_d"]),
    "/helictl/error": ("helictl.Error", ["z11", "z12", "c"]),
    "/helictl/command": ("helictl.Command", ["u1", "u2"]),
    "/helictl/applied": ("helictl.Applied", ["qu1", "qu2"]),
    "/helictl/diagnostics": ("helictl.Diagnostics", ["theta_hat_norm", "delta_hat"]),
}
# the flight's own channels: what the loop knew of each row besides the trace
FLIGHT = {
    "/helictl/supervisor": ("helictl.Supervisor", ["refused", "stopping", "limited"]),
    "/helictl/timing": ("helictl.Timing", ["lateness_ns", "compute_ns", "periods"]),
    "/helictl/network": ("helictl.Network", ["lost"]),
}


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def same(a, b):
    return (math.isnan(a) and math.isnan(b)) or bits(a) == bits(b)


def number(v):
    return math.nan if v is None else float(v)


def main(received_path, flight):
    with open(received_path) as f:
        got = json.load(f)
    with open(f"{flight}/summary.json") as f:
        summary = json.load(f)
    with open(f"{flight}/trace.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert not [e for e in got["errors"] if not e.startswith("timed out")], got["errors"]
    assert got["protocol"] == "foxglove.websocket.v1", got["protocol"]
    assert got["serverInfo"]["name"].startswith("helictl"), got["serverInfo"]
    topics = {c["topic"]: c for c in got["channels"]}
    assert set(topics) == set(CHANNELS) | set(FLIGHT), sorted(topics)
    for topic, (schema_name, fields) in (CHANNELS | FLIGHT).items():
        c = topics[topic]
        assert (c["encoding"], c["schemaEncoding"], c["schemaName"]) == (
            "json",
            "jsonschema",
            schema_name,
        ), c
        schema = json.loads(c["schema"])
        assert set(schema["properties"]) == {"t", *fields}, schema
    # the trace's rows by their timestamp in ns
    by_ns = {round(float(r["t"]) * 1e9): (k, r) for k, r in enumerate(rows)}
    live = summary["live"]
    every = live["every"]
    per_topic = {t: [] for t in CHANNELS | FLIGHT}
    for m in got["messages"]:
        ns = int(m["timestamp"])
        assert ns in by_ns, f"{m['topic']}: no trace row at {ns} ns"
        k, row = by_ns[ns]
        msg = json.loads(m["json"])
        _, fields = (CHANNELS | FLIGHT)[m["topic"]]
        assert set(msg) == {"t", *fields}, msg
        if m["topic"] in FLIGHT:
            # numbers the trace does not hold, but for `refused`
            assert same(number(msg["t"]), float(row["t"])), (msg, row)
            assert all(float(msg[f]) >= 0 and float(msg[f]).is_integer() for f in fields), msg
            if "refused" in msg:
                assert msg["refused"] == float(row["refused"]), (msg, row)
            if "periods" in msg:
                assert msg["periods"] >= 1, msg
            per_topic[m["topic"]].append(k)
            continue
        for name in ["t", *fields]:
            a, b = number(msg[name]), float(row[name])
            assert same(a, b), f"{m['topic']} at {ns} ns: {name} = {a!r}, trace {b!r}"
        per_topic[m["topic"]].append(k)
    counts = {t: len(v) for t, v in per_topic.items()}
    n = counts["/helictl/state"]
    assert n >= 10, f"too few messages: {counts}"
    # The client subscribes channel by channel (one message each), so a row sent between two
    # subscriptions reaches only the channels subscribed by then. From the first row every
    # channel has, each row reaches every channel, to the end.
    first = max(ks[0] for ks in per_topic.values())
    common = [k for k in per_topic["/helictl/state"] if k >= first]
    for t, ks in per_topic.items():
        early = [k for k in ks if k < first]
        assert len(early) <= 20, f"{t}: {len(early)} rows before every channel was subscribed"
        assert ks[len(early):] == common, f"{t}: rows differ from /helictl/state after row {first}"
    # one row in `every` of the trace (by row, not by time: a missed period leaves no row)
    for t, ks in per_topic.items():
        steps = {b - a for a, b in zip(ks, ks[1:])}
        assert steps == {every} and ks[0] % every == 0, f"{t}: rows {sorted(steps)} apart, expected {every}"
    assert live["clients_connected"] >= 1, live
    assert live["rows_dropped"] == 0, live
    assert live["messages_dropped"] == 0, live
    assert live["messages_sent"] == len(got["messages"]), (live, len(got["messages"]))
    print(
        f"live: {len(got['messages'])} messages on {len(counts)} channels "
        f"({n} rows, one in {every}) equal to trace.csv bit for bit"
    )


RIG = {
    "/helictl/state": {"theta": "theta", "psi": "psi", "theta_dot": "theta_dot", "psi_dot": "psi_dot"},
    "/helictl/applied": {"qu1": "v1", "qu2": "v2"},
    "/helictl/rig": {"session": "session", "sample": "sample", "armed": "armed", "watchdog": "watchdog"},
}


def main_rig(received_path, log):
    with open(received_path) as f:
        got = json.load(f)
    with open(f"{log}/rig.csv", newline="") as f:
        rows = {(r["session"], r["sample"]): r for r in csv.DictReader(f)}
    with open(f"{log}/rig-summary.json") as f:
        live = json.load(f)["live"]
    assert not [e for e in got["errors"] if not e.startswith("timed out")], got["errors"]
    assert got["protocol"] == "foxglove.websocket.v1", got["protocol"]
    assert {c["topic"] for c in got["channels"]} == set(RIG), got["channels"]
    # a sample's messages come in channel order: the status names the row of the two before
    pending = []
    checked = 0
    for m in got["messages"]:
        msg = json.loads(m["json"])
        pending.append((m, msg))
        if m["topic"] != "/helictl/rig":
            continue
        key = (str(int(msg["session"])), str(int(msg["sample"])))
        row = rows[key]
        if checked == 0:
            # rows sent while the client was still subscribing reached only some channels
            pending = [p for p in pending if p[0]["timestamp"] == m["timestamp"]]
        for pm, pmsg in pending:
            assert int(pm["timestamp"]) == round(float(row["t"]) * 1e9), (pm, row)
            assert same(number(pmsg["t"]), float(row["t"])), (pmsg, row)
            for field, column in RIG[pm["topic"]].items():
                a, b = number(pmsg[field]), float(row[column])
                assert same(a, b), f"{pm['topic']} at {key}: {field} = {a!r}, rig.csv {b!r}"
        assert len(pending) == 3, pending
        pending = []
        checked += 1
    assert checked >= 10, f"too few samples: {checked}"
    assert live["messages_sent"] == len(got["messages"]), (live, len(got["messages"]))
    print(f"live (rig serve): {checked} samples on 3 channels equal to rig.csv bit for bit")


if __name__ == "__main__":
    if sys.argv[1] == "--rig":
        main_rig(*sys.argv[2:])
    else:
        main(*sys.argv[1:])
