"""sweep() gives the rows of `helictl sweep`, sharded or not, and the Dask example returns
every row."""

from __future__ import annotations

import csv
import importlib.util
import math
import subprocess

import numpy as np
import pytest

import helictl

SWEEP = {
    "scenario": "paper-sim",
    "set": ["sim.duration=1"],
    "controllers": ["proposed", "pd"],
    "seed": 3,
    "grid": [{"key": "controller.proposed.k21", "values": [6, 8]}],
    "monte_carlo": {"draws": 3},
    "random": [{"key": "initial.q1", "dist": "uniform", "low": -0.01, "high": 0.01}],
}


def test_sweep_matches_cli(helictl_bin, tmp_path):
    pd = pytest.importorskip("pandas")
    path = tmp_path / "s.toml"
    path.write_text(
        'scenario = "paper-sim"\nset = ["sim.duration=1"]\ncontrollers = ["proposed", "pd"]\n'
        "seed = 3\n[[grid]]\nkey = \"controller.proposed.k21\"\nvalues = [6, 8]\n"
        "[monte_carlo]\ndraws = 3\n[[random]]\nkey = \"initial.q1\"\ndist = \"uniform\"\n"
        "low = -0.01\nhigh = 0.01\n"
    )
    out = tmp_path / "out"
    subprocess.run([helictl_bin, "--quiet", "sweep", str(path), "--out", str(out)], check=True)
    with open(out / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for df in (helictl.sweep(str(path), jobs=2), helictl.sweep(SWEEP, jobs=1)):
        assert isinstance(df, pd.DataFrame)
        assert list(df.columns) == list(rows[0].keys())
        assert len(df) == len(rows) == 12
        for row, (_, got) in zip(rows, df.iterrows()):
            for k, v in row.items():
                g = got[k]
                if isinstance(g, str):
                    assert g == v, k
                elif v == "":
                    assert math.isnan(g), k
                else:
                    assert float(v) == g, k
    a = helictl.sweep(SWEEP, jobs=1, shard=(0, 2))
    b = helictl.sweep(SWEEP, jobs=1, shard=(1, 2))
    assert a["run_id"].tolist() == [0, 2, 4, 6, 8, 10] and b["run_id"].tolist() == [1, 3, 5, 7, 9, 11]
    assert (b["shard"] == 1).all()


def test_sweep_without_pandas_raises_import_error(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pandas(name, *a, **k):
        if name == "pandas":
            raise ImportError("no pandas")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match=r"helictl\[pandas\]"):
        helictl.sweep(SWEEP, jobs=1, shard=(0, 4))


def test_dask_example_returns_every_row(repo_root):
    pytest.importorskip("dask.distributed")
    spec = importlib.util.spec_from_file_location(
        "dask_sweep", repo_root / "examples" / "python" / "dask_sweep.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from dask.distributed import Client

    sweep = mod.monte_carlo(draws=12, duration=1.0)
    with mod.local_cluster(workers=2, threads=1) as cluster, Client(cluster) as client:
        rows = mod.run(client, sweep, shards=5)
    assert rows["run_id"].tolist() == list(range(24))
    assert (rows["status"] == "ok").all()
    local = helictl.sweep(sweep, jobs=2)
    assert rows.equals(local.assign(shard=rows["shard"]))
