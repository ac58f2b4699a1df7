"""MCAP traces read by the `mcap` package (Foxglove's reader, not helictl's): the channels,
one message per sample on each, every value equal to the CSV trace of the same run."""

from __future__ import annotations

import csv
import json
import subprocess

import pytest

mcap_reader = pytest.importorskip("mcap.reader")

CHANNELS = {
    "/helictl/state": ["theta", "psi", "theta_dot", "psi_dot"],
    "/helictl/reference": ["theta_d", "psi_d"],
    "/helictl/error": ["z11", "z12", "c"],
    "/helictl/command": ["u1", "u2"],
    "/helictl/applied": ["qu1", "qu2"],
    "/helictl/diagnostics": ["theta_hat_norm", "delta_hat"],
}


def run(helictl_bin, out, fmt):
    subprocess.run(
        [helictl_bin, "run", "paper-exp", "--controller", "proposed", "--set",
         "sim.duration=1", "-q", "--format", fmt, "--out", str(out)],
        check=True,
    )


def assert_mcap_equals_csv(mcap_path, csv_path, own=None):
    """The MCAP trace has the channels of CHANNELS and `own` (a flight's own: name → its
    fields), JSON messages with JSON schemas, one message a row on every channel, each
    stamped with the row's time; CHANNELS' values are the CSV's, `own`'s whole counts."""
    own = own or {}
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    with open(mcap_path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == set(CHANNELS) | set(own)
        for c in topics.values():
            assert c.message_encoding == "json"
            assert summary.schemas[c.schema_id].encoding == "jsonschema"
        assert summary.statistics.message_count == len(topics) * len(rows)
        seen = {t: 0 for t in topics}
        for _schema, channel, message in reader.iter_messages():
            k = seen[channel.topic]
            seen[channel.topic] += 1
            body = json.loads(message.data)
            row = rows[k]
            assert body["t"] == float(row["t"])
            assert message.log_time == round(float(row["t"]) * 1e9)
            if channel.topic in own:
                fields = own[channel.topic]
                assert set(body) == {"t", *fields}
                assert all(body[n] >= 0 and float(body[n]).is_integer() for n in fields)
                if channel.topic == "/helictl/supervisor":
                    assert body["refused"] == float(row["refused"])
                continue
            for name in CHANNELS[channel.topic]:
                assert body[name] == float(row[name]), (channel.topic, k, name)
        assert all(n == len(rows) for n in seen.values())


def test_run_mcap_equals_the_csv(helictl_bin, tmp_path):
    run(helictl_bin, tmp_path / "c", "csv")
    run(helictl_bin, tmp_path / "m", "mcap")
    assert_mcap_equals_csv(tmp_path / "m" / "trace.mcap", tmp_path / "c" / "trace.csv")


# a flight's own channels: what the loop knew of each row besides the trace
FLIGHT = {
    "/helictl/supervisor": ["refused", "stopping", "limited"],
    "/helictl/timing": ["lateness_ns", "compute_ns", "periods"],
    "/helictl/network": ["lost"],
}


def test_fly_mcap_equals_its_csv_and_adds_the_flights_channels(helictl_bin, tmp_path):
    out = tmp_path / "f"
    subprocess.run(
        [helictl_bin, "fly", "paper-exp", "--controller", "proposed", "--rig", "sim",
         "--duration", "1", "-q", "--format", "mcap", "--out", str(out)],
        check=True,
    )
    assert_mcap_equals_csv(out / "trace.mcap", out / "trace.csv", FLIGHT)
