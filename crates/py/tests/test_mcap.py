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


def test_run_mcap_equals_the_csv(helictl_bin, tmp_path):
    run(helictl_bin, tmp_path / "c", "csv")
    run(helictl_bin, tmp_path / "m", "mcap")
    with open(tmp_path / "c" / "trace.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    with open(tmp_path / "m" / "trace.mcap", "rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == set(CHANNELS)
        for c in topics.values():
            assert c.message_encoding == "json"
            assert summary.schemas[c.schema_id].encoding == "jsonschema"
        assert summary.statistics.message_count == len(CHANNELS) * len(rows)
        seen = {t: 0 for t in CHANNELS}
        for schema, channel, message in reader.iter_messages():
            k = seen[channel.topic]
            seen[channel.topic] += 1
            body = json.loads(message.data)
            row = rows[k]
            assert body["t"] == float(row["t"])
            assert message.log_time == round(float(row["t"]) * 1e9)
            for name in CHANNELS[channel.topic]:
                assert body[name] == float(row[name]), (channel.topic, k, name)
        assert all(n == len(rows) for n in seen.values())
