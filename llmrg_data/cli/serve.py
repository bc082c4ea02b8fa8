"""``llmrg-data serve`` (the evaluation server, its worker, its admin) and ``llmrg-data submit`` (the client).

llmrg-data serve admin create-team "Lab A" --board board/
llmrg-data serve --board board/ --data prepared/talk2car
llmrg-data submit runs/cm-test.jsonl --server http://127.0.0.1:8000 --token TOKEN --method CM --split test --wait
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from llmrg_data.cli.common import PlainUsageCommand, examples

serve_app = typer.Typer(
    help="Host a board: an evaluation server with hidden labels, team tokens, limits and a job queue.",
    invoke_without_command=True,
    epilog=examples(
        'llmrg-data serve admin create-team "Lab A" --board board/',
        "llmrg-data serve --board board/ --data prepared/talk2car",
    ),
)
admin_app = typer.Typer(
    help="Teams, tokens, limits, publishing and the audit log.",
    no_args_is_help=True,
    epilog=examples(
        'llmrg-data serve admin create-team "Lab A" --board board/', "llmrg-data serve admin audit --board board/"
    ),
)
serve_app.add_typer(admin_app, name="admin")

BOARD = typer.Option(None, "--board", help="The board folder (created if absent).")
DATA = typer.Option(None, "--data", help="Prepared data folder (llmrg-data prepare output) with the splits to score.")
STORE = typer.Option(None, "--store", help="Uploads and the built page (default: BOARD/.serve).")
DB = typer.Option(
    None, "--db", help="Database URL: sqlite:///PATH (default: STORE/serve.db) or postgresql://USER@HOST/DB."
)
LEASE = typer.Option(120.0, "--lease", help="Seconds a worker holds a job before another may take it.")
TEAM_JOBS = typer.Option(1, "--team-jobs", min=1, help="Jobs of one team scored at the same time.")


def register(app: typer.Typer) -> None:
    """Add the ``serve`` group and the ``submit`` command to the main app."""
    app.add_typer(serve_app, name="serve", rich_help_panel="Publishing")
    app.command(
        "submit",
        cls=PlainUsageCommand,
        rich_help_panel="Publishing",
        epilog=examples(
            "llmrg-data submit runs/cm-test.jsonl --server http://127.0.0.1:8000 --token TOKEN --method CM "
            "--split test --wait"
        ),
    )(submit_command)


def _settings(
    board: Optional[Path], data: Optional[Path], store: Optional[Path], db: Optional[str], **limits: Any
) -> Any:
    from leaderboard.serve.settings import ServeSettings, default_db_url, default_store
    from llmrg_data.errors import InputError

    if board is None:
        raise InputError(None, "pass --board BOARD (the board folder the server publishes to)")
    store = store or default_store(board)
    return ServeSettings(
        board=board.resolve(),
        data=(data or board).resolve(),
        store=store.resolve(),
        db_url=db or default_db_url(store),
        **limits,
    )


def _print(message: str) -> None:
    from llmrg_data.cli.common import console

    console().print(message, highlight=False, markup=False, soft_wrap=True)


@serve_app.callback()
def serve_command(
    ctx: typer.Context,
    board: Optional[Path] = BOARD,
    data: Optional[Path] = DATA,
    store: Optional[Path] = STORE,
    db: Optional[str] = DB,
    host: str = typer.Option("127.0.0.1", "--host", help="Address to bind (default: this machine only)."),
    port: int = typer.Option(8000, "--port", help="Port to bind."),
    hidden: Optional[list[str]] = typer.Option(
        None, "--hidden", help="A split whose labels stay hidden (repeatable; default: test). --hidden none: none."
    ),
    workers: int = typer.Option(1, "--workers", min=0, help="Worker processes to start beside the server."),
    no_worker: bool = typer.Option(False, "--no-worker", help="Start no worker (run llmrg-data serve worker)."),
    max_upload_mib: float = typer.Option(100.0, "--max-upload-mib", help="Largest predictions file accepted (MiB)."),
    daily_limit: int = typer.Option(5, "--daily-limit", min=0, help="Submissions per team per split per UTC day."),
    min_bucket: int = typer.Option(
        20, "--min-bucket", min=1, help="Smallest breakdown bucket shown for a hidden split (samples)."
    ),
    lease: float = LEASE,
    auth_failures: int = typer.Option(
        10, "--auth-failures", min=1, help="Failed authentications per client address per minute before a 429."
    ),
    team_jobs: int = TEAM_JOBS,
    admin_only_publish: bool = typer.Option(
        False, "--admin-only-publish", help="Only the admin publishes (default: a team may publish its own)."
    ),
    forwarded_allow_ips: Optional[list[str]] = typer.Option(
        None,
        "--forwarded-allow-ips",
        help="Proxy addresses trusted for X-Forwarded-For (repeatable; docs/serving.md). Default: none.",
    ),
    upgrade_db: bool = typer.Option(False, "--upgrade-db", help="Migrate the database to this version, then exit."),
) -> None:
    """Serve the board: the API, the page at /, the form at /submit, and a worker that scores uploads."""
    if ctx.invoked_subcommand is not None:
        return
    from llmrg_data.errors import InputError

    settings = _settings(
        board,
        data,
        store,
        db,
        hidden=tuple(h for h in (hidden or ["test"]) if h != "none"),
        max_upload_bytes=int(max_upload_mib * (1 << 20)),
        daily_limit=daily_limit,
        min_bucket=min_bucket,
        lease_seconds=lease,
        auth_failures=auth_failures,
        team_jobs=team_jobs,
        team_publish=not admin_only_publish,
    )
    if upgrade_db:
        from leaderboard.serve.db import upgrade_database

        _print(f"database at revision {upgrade_database(settings.db_url)}")
        return
    if data is None:
        raise InputError(None, "pass --data PREPARED_DIR (the prepared splits the worker scores against)")
    if not settings.data.is_dir():
        raise InputError(settings.data, "data folder not found")
    from leaderboard.serve.process import serve

    _print(f"serving {settings.board} on http://{host}:{port}/ (hidden: {', '.join(settings.hidden) or 'none'})")
    serve(
        settings,
        host=host,
        port=port,
        workers=0 if no_worker else workers,
        forwarded_allow_ips=forwarded_allow_ips or (),
    )


@serve_app.command("worker", epilog=examples("llmrg-data serve worker --board board/ --data prepared/talk2car"))
def worker_command(
    board: Optional[Path] = BOARD,
    data: Optional[Path] = DATA,
    store: Optional[Path] = STORE,
    db: Optional[str] = DB,
    lease: float = LEASE,
    team_jobs: int = TEAM_JOBS,
    once: bool = typer.Option(False, "--once", help="Stop when no job is ready."),
) -> None:
    """Take jobs from the queue and score or publish them (one or more of these beside the server)."""
    from leaderboard.serve.db import open_database
    from leaderboard.serve.worker import run_worker
    from llmrg_data.cli.common import err_console

    settings = _settings(board, data, store, db, lease_seconds=lease, team_jobs=team_jobs)

    def say(line: str) -> None:
        err_console().print(line, highlight=False, markup=False, soft_wrap=True)

    count = run_worker(settings, open_database(settings.db_url), once=once, say=say)
    _print(f"ran {count} job(s)")


def _engine(board: Optional[Path], store: Optional[Path], db: Optional[str]) -> Any:
    from leaderboard.serve.db import open_database

    return open_database(_settings(board, None, store, db).db_url)


@admin_app.command(
    "create-team", cls=PlainUsageCommand, epilog=examples('llmrg-data serve admin create-team "Lab A" --board board/')
)
def create_team_command(
    name: str = typer.Argument(..., metavar="NAME", help="Team name (shown on the board)."),
    board: Optional[Path] = BOARD,
    store: Optional[Path] = STORE,
    db: Optional[str] = DB,
    admin: bool = typer.Option(False, "--admin", help="An admin team: its token may publish and see everything."),
) -> None:
    """Create a team and print its token (once: only its hash is stored)."""
    from leaderboard.serve.admin import create_team

    token = create_team(_engine(board, store, db), name, is_admin=admin)
    _print(f"team {name!r} created; its token (shown once, keep it secret):")
    _print(token)


@admin_app.command(
    "revoke-token",
    cls=PlainUsageCommand,
    epilog=examples('llmrg-data serve admin revoke-token "Lab A" --board board/ --new'),
)
def revoke_token_command(
    name: str = typer.Argument(..., metavar="NAME", help="Team name."),
    board: Optional[Path] = BOARD,
    store: Optional[Path] = STORE,
    db: Optional[str] = DB,
    new: bool = typer.Option(False, "--new", help="Also issue a fresh token (printed once)."),
) -> None:
    """Revoke every token of a team (requests with them get 401 from now on)."""
    from leaderboard.serve.admin import revoke_tokens

    count, token = revoke_tokens(_engine(board, store, db), name, new=new)
    _print(f"revoked {count} token(s) of {name!r}")
    if token:
        _print(f"new token (shown once): {token}")


@admin_app.command(
    "set-limit", cls=PlainUsageCommand, epilog=examples('llmrg-data serve admin set-limit "Lab A" 10 --board board/')
)
def set_limit_command(
    name: str = typer.Argument(..., metavar="NAME", help="Team name."),
    limit: int = typer.Argument(
        ..., metavar="LIMIT", help="Submissions per split per UTC day (-1: the server's --daily-limit)."
    ),
    board: Optional[Path] = BOARD,
    store: Optional[Path] = STORE,
    db: Optional[str] = DB,
) -> None:
    """Set a team's own daily limit."""
    from leaderboard.serve.admin import set_limit

    set_limit(_engine(board, store, db), name, None if limit == -1 else limit)
    _print(f"{name!r}: {'the server default' if limit == -1 else limit} submission(s) per split per day")


@admin_app.command("list", epilog=examples("llmrg-data serve admin list --board board/"))
def list_command(board: Optional[Path] = BOARD, store: Optional[Path] = STORE, db: Optional[str] = DB) -> None:
    """List the teams: tokens, limit, submissions."""
    from leaderboard.serve.admin import list_teams

    for team in list_teams(_engine(board, store, db)):
        limit = "default" if team["daily_limit"] is None else team["daily_limit"]
        role = " (admin)" if team["is_admin"] else ""
        _print(
            f"{team['id']}  {team['name']}{role}  tokens {team['tokens']}  limit {limit}  "
            f"submissions {team['submissions']}"
        )


def _publish(sub_id: int, board: Optional[Path], store: Optional[Path], db: Optional[str], publish: bool) -> None:
    from leaderboard.serve.admin import queue_publish

    settings = _settings(board, None, store, db)
    from leaderboard.serve.db import open_database

    sub = queue_publish(open_database(settings.db_url), settings, sub_id, publish=publish)
    _print(f"submission {sub_id} ({sub['method']}, {sub['team']}): {sub['publish_job'] or 'nothing to do'}")


@admin_app.command(
    "publish", cls=PlainUsageCommand, epilog=examples("llmrg-data serve admin publish 12 --board board/")
)
def publish_command(
    sub_id: int = typer.Argument(..., metavar="ID", help="Submission id."),
    board: Optional[Path] = BOARD,
    store: Optional[Path] = STORE,
    db: Optional[str] = DB,
) -> None:
    """Queue a scored submission for the board (the worker adds it and rebuilds the page)."""
    _publish(sub_id, board, store, db, True)


@admin_app.command(
    "unpublish", cls=PlainUsageCommand, epilog=examples("llmrg-data serve admin unpublish 12 --board board/")
)
def unpublish_command(
    sub_id: int = typer.Argument(..., metavar="ID", help="Submission id."),
    board: Optional[Path] = BOARD,
    store: Optional[Path] = STORE,
    db: Optional[str] = DB,
) -> None:
    """Queue removing a submission's entry from the board."""
    _publish(sub_id, board, store, db, False)


@admin_app.command("audit", epilog=examples("llmrg-data serve admin audit --board board/ --limit 50"))
def audit_command(
    board: Optional[Path] = BOARD,
    store: Optional[Path] = STORE,
    db: Optional[str] = DB,
    limit: int = typer.Option(100, "--limit", min=1, help="Lines to show, newest first."),
) -> None:
    """The audit log: who submitted, published or revoked what, when and from where."""
    import datetime as dt

    from leaderboard.serve.audit_log import entries

    for line in entries(_engine(board, store, db), limit):
        when = dt.datetime.fromtimestamp(line["at"], dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S")
        _print(
            f"{when}  {line['actor']}  {line['action']}  {line['target']}  from {line['client'] or '-'}  "
            f"{line['detail'] or ''}".rstrip()
        )


def submit_command(
    predictions: Path = typer.Argument(
        ..., metavar="PREDICTIONS", help="Predictions: .jsonl, .json, .csv or .parquet."
    ),
    server: str = typer.Option(..., "--server", help="The server's URL, e.g. http://127.0.0.1:8000."),
    token: str = typer.Option(..., "--token", envvar="LLMRG_TOKEN", help="The team's token (or $LLMRG_TOKEN)."),
    method: str = typer.Option(..., "--method", help="Method name as shown on the board."),
    split: str = typer.Option(..., "--split", help="The split the predictions are for (e.g. test)."),
    paper_url: Optional[str] = typer.Option(None, "--paper-url", help="Link to the paper (http/https)."),
    code_url: Optional[str] = typer.Option(None, "--code-url", help="Link to the code (http/https)."),
    wait: bool = typer.Option(False, "--wait", help="Wait for the score and print it as `llmrg-data score` does."),
) -> None:
    """Upload a predictions file to a board's server; with --wait, print its result (exit 2 if refused or failed)."""
    from leaderboard.serve.client import submit_file, wait_for

    sub = submit_file(predictions, server, token, method, split, paper_url=paper_url, code_url=code_url)
    _print(f"submission {sub['id']} {sub['state']} ({sub['file_name']}, sha256 {sub['sha256'][:12]}…)")
    if not wait:
        return
    from llmrg_data.cli.common import console, warn
    from llmrg_data.cli.render import print_report

    done = wait_for(server, token, sub["id"], path=predictions)
    result = done["result"]
    for message in result.get("warnings") or []:
        warn(message)
    print_report(console(), result)
