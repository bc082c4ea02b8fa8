"""Benchmark: ``llmrg-data serve`` under load, against the bare scoring time of the same file in the same run.

    python benchmarks/serve_load.py [--rounds 5] [--uploads 100] [--poll 0.05] [--workers 1] [--postgres URL]

The data is the real Talk2Car test split (2,447 rows, from ../shared/data, predictions: the C4AV
baseline's test rows) when present, else the synthetic Talk2Car (and the row count is printed).
Measured in one run, for SQLite and (with ``--postgres`` or $LLMRG_TEST_POSTGRES_URL) PostgreSQL:

- bare: :func:`leaderboard.evaluator_calls.score` of the file in this process, the call the worker makes
  (``evaluators.score_predictions`` under the board's rule, 1,000 bootstrap resamples), median of 5
  after one warm-up;
- upload-to-result with 1 client and with 4 concurrent clients (each uploads, polls every
  ``--poll`` seconds (default 0.05: each poll is a request the server answers on the worker's
  two cores) until ``done``, uploads again; ``--rounds`` each), one worker, after one warm-up job (the
  worker's first job imports the scorer): p50 / p95 and the ratio to bare.
  Each time is split, from the database's stamps, into queueing (uploaded -> taken by the worker),
  scoring (taken -> result stored) and the rest (the upload itself, the worker's 0.1 s poll, the
  client's poll);
- uploads accepted per second: 4 clients upload ``--uploads`` files as fast as they can while the
  worker scores (target >= 20/s).
Targets on this 2-core machine: p95 at 4 clients <= 2.5x bare; >= 20 uploads/s.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]
SHARED = REPO.parent / "shared" / "data" / "talk2car"


def _data(work: Path) -> tuple[Path, Path, str]:
    """(prepared test split, predictions file, what they are)."""
    import pyarrow.parquet as pq

    from llmrg_data.loaders.talk2car import prepare_talk2car

    if (SHARED / "test_commands.json").is_file() and (SHARED / "predictions" / "c4av_baseline.json").is_file():
        root = work / "talk2car"
        (root / "commands").mkdir(parents=True)
        shutil.copy(SHARED / "test_commands.json", root / "commands")
        prepared = prepare_talk2car(root, work / "prepared", splits=["test"]).paths["test"]
        ids = set(pq.read_table(prepared, columns=["sample_id"]).column(0).to_pylist())
        c4av = json.loads((SHARED / "predictions" / "c4av_baseline.json").read_text())
        pred = work / "c4av-test.jsonl"
        with open(pred, "w", encoding="utf-8") as handle:
            for sample_id, box in c4av.items():
                if sample_id in ids:
                    handle.write(json.dumps({"sample_id": sample_id, "box": box}) + "\n")
        return prepared, pred, f"Talk2Car test ({len(ids):,} rows), C4AV baseline predictions"
    from serve_support import make_board, prepare_splits

    data = prepare_splits(work / "synthetic")
    board = make_board(work, "sqlite://", data)
    pred = board.predictions("synthetic-test.jsonl")
    return data / "test.parquet", pred, f"synthetic Talk2Car test ({len(board.rows['test'])} rows; no ../shared/data)"


def _bare(prepared: Path, pred: Path) -> float:
    from leaderboard.evaluator_calls import score
    from leaderboard.records import BoardConfig

    config = BoardConfig()
    score(pred, prepared, config)
    times = []
    for _ in range(5):
        start = time.perf_counter()
        score(pred, prepared, config)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _fresh_postgres(admin_url: str) -> tuple[str, Any]:
    import secrets

    import sqlalchemy as sa

    name = f"llmrg_bench_{secrets.token_hex(4)}"
    engine = sa.create_engine(admin_url.replace("postgresql:", "postgresql+psycopg:", 1), isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.exec_driver_sql(f'CREATE DATABASE "{name}"')

    def drop() -> None:
        with engine.connect() as conn:
            conn.exec_driver_sql(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        engine.dispose()

    return admin_url.rsplit("/", 1)[0] + "/" + name, drop


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q * (len(ordered) - 1))))]


def _one_db(
    db_url: str, prepared: Path, pred: Path, work: Path, rounds: int, uploads: int, poll: float, workers: int
) -> dict[str, Any]:
    import httpx
    import sqlalchemy as sa
    from serve_support import Server

    from leaderboard.serve.admin import create_team
    from leaderboard.serve.db import jobs, open_database, submissions

    data = work / "data"
    data.mkdir(parents=True)
    shutil.copy(prepared, data / "test.parquet")
    engine = open_database(db_url)
    tokens = [create_team(engine, f"Team {i}") for i in range(4)]
    args = ["--board", str(work / "board"), "--data", str(data), "--store", str(work / "store"), "--db", db_url]
    server = Server([*args, "--daily-limit", "100000", "--workers", str(workers)], work / "server.log")
    body = pred.read_bytes()

    def upload(client: httpx.Client, token: str) -> Any:
        return client.post(
            f"{server.url}/api/submissions",
            headers={"Authorization": f"Bearer {token}"},
            data={"method": "C4AV", "split": "test"},
            files={"file": (pred.name, body)},
        )

    def closed_loop(token: str, count: int = rounds) -> list[tuple[int, float]]:
        out = []
        with httpx.Client(timeout=120) as client:
            for _ in range(count):
                start = time.perf_counter()
                sub = upload(client, token).json()
                while True:
                    state = client.get(
                        f"{server.url}/api/submissions/{sub['id']}", headers={"Authorization": f"Bearer {token}"}
                    ).json()["state"]
                    if state in ("done", "failed"):
                        break
                    time.sleep(poll)
                assert state == "done", state
                out.append((sub["id"], time.perf_counter() - start))
        return out

    def phase(clients: int) -> dict[str, Any]:
        with ThreadPoolExecutor(clients) as pool:
            samples = [s for part in pool.map(closed_loop, tokens[:clients]) for s in part]
        with engine.connect() as conn:
            stamps = {
                row.id: row
                for row in conn.execute(
                    sa.select(submissions.c.id, submissions.c.created_at, submissions.c.scored_at, jobs.c.started_at)
                    .join(jobs, jobs.c.submission_id == submissions.c.id)
                    .where(jobs.c.kind == "score", submissions.c.id.in_([s[0] for s in samples]))
                ).all()
            }
        totals = [t for _, t in samples]
        queue = [stamps[i].started_at - stamps[i].created_at for i, _ in samples]
        scoring = [stamps[i].scored_at - stamps[i].started_at for i, _ in samples]
        return {
            "p50": _percentile(totals, 0.5),
            "p95": _percentile(totals, 0.95),
            "queue": statistics.median(queue),
            "queue_p95": _percentile(queue, 0.95),
            "scoring": statistics.median(scoring),
            "rest": statistics.median(t - q - s for t, q, s in zip(totals, queue, scoring)),
            "n": len(samples),
        }

    try:
        closed_loop(tokens[0], 1)  # warm-up: the worker's first job imports the scorer
        one = phase(1)
        four = phase(4)
        start = time.perf_counter()
        per_client = uploads // 4

        def burst(token: str) -> int:
            with httpx.Client(timeout=120) as client:
                return sum(upload(client, token).status_code == 202 for _ in range(per_client))

        with ThreadPoolExecutor(4) as pool:
            accepted = sum(pool.map(burst, tokens))
        elapsed = time.perf_counter() - start
        with engine.connect() as conn:
            scored_meanwhile = conn.execute(
                sa.select(sa.func.count())
                .select_from(submissions)
                .where(submissions.c.scored_at.is_not(None), submissions.c.scored_at >= time.time() - elapsed)
            ).scalar_one()
    finally:
        server.stop()
        engine.dispose()
    return {"one": one, "four": four, "rate": accepted / elapsed, "accepted": accepted, "scored": scored_meanwhile}


def main() -> None:
    """Run the benchmark and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="Uploads per client in the latency phases.")
    parser.add_argument("--uploads", type=int, default=100, help="Uploads in the throughput phase.")
    parser.add_argument("--poll", type=float, default=0.05, help="Seconds between a client's status requests.")
    parser.add_argument("--workers", type=int, default=1, help="Worker processes beside the server (targets: 1).")
    parser.add_argument("--postgres", default=os.environ.get("LLMRG_TEST_POSTGRES_URL"), help="PostgreSQL server URL.")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="llmrg-serve-bench-"))
    try:
        prepared, pred, what = _data(work)
        bare = _bare(prepared, pred)
        print(f"data: {what}; predictions {pred.stat().st_size / 1e3:.0f} kB")
        print(f"bare leaderboard.evaluator_calls.score (median of 5, warm): {bare:.3f} s; {args.workers} worker(s)")
        results = {
            "sqlite": _one_db(
                f"sqlite:///{work / 'sqlite' / 'serve.db'}",
                prepared,
                pred,
                work / "sqlite",
                args.rounds,
                args.uploads,
                args.poll,
                args.workers,
            )
        }
        if args.postgres:
            url, drop = _fresh_postgres(args.postgres)
            try:
                results["postgresql"] = _one_db(
                    url, prepared, pred, work / "postgresql", args.rounds, args.uploads, args.poll, args.workers
                )
            finally:
                drop()
        else:
            print("postgresql: skipped (no --postgres URL or $LLMRG_TEST_POSTGRES_URL)")
        print()
        print(f"{'':44}" + "".join(f"{name:>22}" for name in results))
        for label, key in (("1 client", "one"), ("4 concurrent clients", "four")):
            for stat in ("p50", "p95"):
                cells = "".join(f"{r[key][stat]:>9.3f} s ({r[key][stat] / bare:4.2f}x)" for r in results.values())
                print(f"{label + ': upload-to-result ' + stat:44}{cells}")
            for stat, name in (
                ("queue", "queueing (median)"),
                ("scoring", "worker scoring (median)"),
                ("rest", "the rest (median)"),
            ):
                cells = "".join(f"{r[key][stat]:>11.3f} s{'':9}" for r in results.values())
                print(f"{label + ': ' + name:44}{cells}")
        cells = "".join(f"{r['rate']:>11.1f} /s{'':8}" for r in results.values())
        print(f"{'uploads accepted per second (4 clients)':44}{cells}")
        cells = "".join(f"{r['scored']:>11d}{'':11}" for r in results.values())
        print(f"{'   ... jobs the worker scored meanwhile':44}{cells}")
        four = ", ".join(f"{r['four']['p95'] / bare:.2f}x" for r in results.values())
        rates = ", ".join(f"{r['rate']:.1f}" for r in results.values())
        print(f"\ntargets: p95 at 4 clients <= 2.5x bare: {four}; >= 20 uploads/s: {rates}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
