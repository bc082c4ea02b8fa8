"""``llmrg-data serve`` as processes: uvicorn serving the app, and the workers beside it.

serve(settings, host="127.0.0.1", port=8000, workers=1)   # until interrupted; the workers are stopped by PID
worker_main(settings)                                      # the worker process's body
"""

from __future__ import annotations

import multiprocessing
import sys
from collections.abc import Sequence

from leaderboard.serve.settings import ServeSettings


def _say(line: str) -> None:
    sys.stderr.write(line + "\n")
    sys.stderr.flush()


def worker_main(settings: ServeSettings) -> None:
    """Run a worker until stopped (the database must be at the head revision)."""
    from leaderboard.serve.db import open_database
    from leaderboard.serve.worker import run_worker

    try:
        run_worker(settings, open_database(settings.db_url), say=_say)
    except KeyboardInterrupt:
        pass


def serve(
    settings: ServeSettings,
    host: str = "127.0.0.1",
    port: int = 8000,
    workers: int = 1,
    forwarded_allow_ips: Sequence[str] = (),
) -> None:
    """Serve the app with uvicorn, ``workers`` worker processes beside it (0: none), until interrupted."""
    import uvicorn

    from leaderboard.serve.app import create_app

    app = create_app(settings)  # refuses an un-migrated database before anything starts
    if app.state.stale_parts:
        _say(f"removed {app.state.stale_parts} partial upload(s) left by a stopped server")
    children = []
    for number in range(workers):
        child = multiprocessing.get_context("spawn").Process(
            target=worker_main, args=(settings,), name=f"llmrg-worker-{number + 1}"
        )
        child.start()
        children.append(child)
        _say(f"worker started (pid {child.pid})")
    try:
        uvicorn.run(
            app,
            host=host,
            port=port,
            proxy_headers=bool(forwarded_allow_ips),
            forwarded_allow_ips=list(forwarded_allow_ips) or None,
            log_level="warning",
        )
    finally:
        for child in children:
            if child.is_alive():
                child.terminate()
        for child in children:
            child.join(10)
