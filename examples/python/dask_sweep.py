"""A Monte Carlo sweep spread over a Dask cluster.

The sweep (random initial conditions × the proposed and finite-time controllers on
paper-sim) is cut into shards without any coordination: shard ``i`` of ``n`` runs the runs
``r`` with ``r % n == i``, and every run is a pure function of the sweep and its run id, so
the shards can run on any worker, in any order, and their rows concatenate into exactly the
rows of the unsharded sweep. Each task calls ``helictl.sweep(..., jobs=1, shard=(i, n))``:
one thread per task, since Dask already runs one task per worker thread.

    pip install ./crates/py "dask[distributed]" pandas
    python examples/python/dask_sweep.py --draws 50 --workers 2

On a Slurm cluster the same code runs with dask-jobqueue (``pip install dask-jobqueue``):
``--slurm --jobs 8`` starts 8 Slurm jobs of one worker each through
``dask_jobqueue.SLURMCluster`` (queue, account and walltime as your site requires: edit
``slurm_cluster`` below or set them in ``~/.config/dask/jobqueue.yaml``). The helictl
package must be installed in the Python environment the jobs start (a shared virtualenv).
To use a scheduler that is already running, give ``--scheduler tcp://HOST:8786``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any, Dict, Optional

import helictl


def monte_carlo(draws: int, duration: float, seed: int = 7) -> Dict[str, Any]:
    """The sweep, as a dict of the sweep-file format (sweeps/README.md)."""
    return {
        "description": "random initial conditions on paper-sim, proposed vs finite-time",
        "scenario": "paper-sim",
        "set": [f"sim.duration={duration}"],
        "controllers": ["proposed", "finite-time"],
        "seed": seed,
        "monte_carlo": {"draws": draws},
        "random": [
            {"key": "initial.q1", "dist": "uniform", "low": -0.012, "high": 0.012},
            {"key": "initial.q2", "dist": "uniform", "low": -0.05, "high": 0.05},
        ],
    }


def run_shard(sweep: Dict[str, Any], index: int, count: int) -> Any:
    """One task: shard ``index`` of ``count`` on one thread."""
    return helictl.sweep(sweep, jobs=1, shard=(index, count), progress=False)


def run(client: Any, sweep: Dict[str, Any], shards: Optional[int] = None) -> Any:
    """Runs ``sweep`` on the cluster behind ``client``; returns every row, in run-id order."""
    import pandas as pd

    if shards is None:
        threads = sum(client.nthreads().values())
        shards = max(1, 4 * threads)  # a few shards per thread balance uneven run times
    futures = [client.submit(run_shard, sweep, i, shards, pure=False) for i in range(shards)]
    parts = client.gather(futures)
    return pd.concat(parts, ignore_index=True).sort_values("run_id", ignore_index=True)


def local_cluster(workers: int, threads: int) -> Any:
    """A LocalCluster on this machine (loopback only, no dashboard)."""
    from dask.distributed import LocalCluster

    return LocalCluster(
        n_workers=workers,
        threads_per_worker=threads,
        host="127.0.0.1",
        dashboard_address=None,
        processes=True,
    )


def slurm_cluster(jobs: int) -> Any:  # pragma: no cover - needs a Slurm site
    """Workers as Slurm jobs, through dask-jobqueue."""
    from dask_jobqueue import SLURMCluster

    cluster = SLURMCluster(cores=2, processes=1, memory="2GB", walltime="00:30:00")
    cluster.scale(jobs=jobs)
    return cluster


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=50, help="Monte Carlo draws (runs = 2 × draws)")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time per run (s)")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    ap.add_argument("--threads", type=int, default=1, help="threads per worker")
    ap.add_argument("--slurm", action="store_true", help="use dask-jobqueue's SLURMCluster")
    ap.add_argument("--jobs", type=int, default=4, help="Slurm jobs (with --slurm)")
    ap.add_argument("--scheduler", help="address of a running Dask scheduler")
    ap.add_argument("--out", help="write the rows to this CSV file")
    args = ap.parse_args()

    from dask.distributed import Client

    if args.scheduler:
        cluster, client = None, Client(args.scheduler)
    else:
        cluster = slurm_cluster(args.jobs) if args.slurm else local_cluster(args.workers, args.threads)
        client = Client(cluster)
    try:
        start = time.perf_counter()
        rows = run(client, monte_carlo(args.draws, args.duration))
        wall = time.perf_counter() - start
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    ok = rows[rows["status"] == "ok"]
    print(f"{len(rows)} runs in {wall:.1f} s ({(rows['status'] != 'ok').sum()} not ok)")
    summary = ok.groupby("controller")[["theta.rms", "psi.rms", "settling_time"]].describe(
        percentiles=[0.5, 0.95]
    )
    print(summary.T.to_string())
    if args.out:
        rows.to_csv(args.out, index=False)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
