"""``llmrg-data methods`` and ``llmrg-data run``: list the registered methods, run one over a split.

llmrg-data methods [--verbose]
llmrg-data run largest --data prepared/talk2car/val.parquet --out runs/largest.jsonl
llmrg-data run llm-wrapper --data val.parquet --out runs/wrapper.jsonl \\
    --llm-url http://127.0.0.1:8080/v1 --llm-model gemma-3-270m --concurrency 16
llmrg-data run llm-rg --data val.parquet --out runs/llm-rg.jsonl --config paper/llm-rg --positions lidar \\
    --images /data/talk2car --set options.max_candidates=16
llmrg-data run llm-rg --data val.parquet --out runs/llm-rg.jsonl --config llm-rg.toml \\
    --engine ray --gpus-per-worker 1          # one actor per GPU (docs/scale-out.md)

Re-running the same command after a crash or kill -9 resumes; ``--overwrite`` starts over.
Ctrl-C (SIGINT, also under a pipe or nohup) or SIGTERM stops the run with one line: the rows
saved and the command that resumes (exit 130, or 143 for SIGTERM). The run's end says in lines
that stand out when rows failed, most rows fell back, echoed or hit backend errors, or a server
refused structured output; it exits 1 when every row failed.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any, Optional

import typer

# The library's messages name run_method's Python arguments; `run` says its own flags instead.
RUN_FLAGS = {
    "overwrite=True": "--overwrite",
    " in config=": "=... with --set",
    "options.candidates='detector' with a [detector] backend": "--candidates detector --detector-path DIR",
    "set images=ROOT": "pass --images ROOT",
    "images=": "--images ",
    "engine='ray'": "--engine ray",
    "engine='local'": "--engine local",
    "engine=": "--engine ",
    "leave out address=": "leave out --address",
    "address=": "--address ",
    "workers=": "--workers ",
    "gpus_per_worker=": "--gpus-per-worker ",
    "cpus_per_worker=": "--cpus-per-worker ",
    **{
        f"give a [{role}] table or backends={{{role!r}: ...}}": f"give {flag} or a [{role}] table"
        for role, flag in (
            ("llm", "--llm-url/--llm-model or --llm-path"),
            ("vlm", "--vlm-url/--vlm-model or --vlm-path"),
            ("detector", "--detector-path"),
            ("captioner", "--set captioner.path=FOLDER"),
        )
    },
}


def register(app: typer.Typer) -> None:
    """Add ``methods`` and ``run`` to the main app."""
    from llmrg_data.cli.common import PlainUsageCommand, examples

    app.command("methods", rich_help_panel="Methods", epilog=examples("llmrg-data methods", "llmrg-data methods -v"))(
        methods_command
    )
    app.command(
        "run",
        cls=PlainUsageCommand,
        no_args_is_help=True,
        rich_help_panel="Methods",
        epilog=examples(
            "llmrg-data run category-match --data prepared/talk2car/val.parquet --out runs/cm-val.jsonl",
            "llmrg-data run llm-rg --data prepared/talk2car/val.parquet --out runs/llm-rg-val.jsonl "
            "--config run.toml --images Talk2Car/images",
        ),
    )(run_command)
    app.command(
        "merge",
        cls=PlainUsageCommand,
        no_args_is_help=True,
        rich_help_panel="Methods",
        epilog=examples("llmrg-data merge runs/cm-val.jsonl runs/cm-test.jsonl --out runs/cm.jsonl"),
    )(merge_command)


def merge_command(
    parts: list[Path] = typer.Argument(
        ..., metavar="PARTS...", help="Predictions files of complete runs of one method (e.g. val and test)."
    ),
    out: Path = typer.Option(..., "--out", help="The merged predictions file (JSONL); its .meta.json lists the parts."),
) -> None:
    """Merge one method's runs on several splits into one submission file (e.g. for the leaderboard)."""
    from rich.text import Text

    from llmrg_data.cli.common import console
    from methods.output import merge_predictions

    path = merge_predictions(parts, out)
    shown = console()
    shown.print(f"merged {len(parts)} run{'s' if len(parts) != 1 else ''}:", highlight=False)
    for part in parts:  # each path whole on its own line (80 columns, a CI log)
        shown.print(Text.assemble(("  from ", "dim"), str(part)), soft_wrap=True)
    shown.print(Text.assemble(("  wrote ", "dim"), str(path)), soft_wrap=True)


def methods_command(
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Also list each method's options."),
) -> None:
    """List the registered methods (entry-point group llmrg_data.methods), one line each."""
    from rich.markup import escape
    from rich.table import Table

    from llmrg_data.cli.common import console
    from methods.registry import method_infos

    infos = method_infos()
    table = Table(title=f"{len(infos)} methods", title_justify="left")
    for column in ("method", "version", "models", "description"):
        table.add_column(column)
    for info in infos:
        table.add_row(info.name, info.version, ", ".join(info.roles) or "none", info.description)
    console().print(table)
    if verbose:
        for info in infos:
            if not info.options:
                continue
            options = Table(title=escape(f"{info.name} options ([options] in the run config)"), title_justify="left")
            for column in ("option", "default", "choices", "help"):
                options.add_column(column)
            for name, option in info.options.items():
                default = "required" if option.required else repr(option.default)
                choices = ", ".join(map(str, option.choices)) if option.choices else ""
                options.add_row(name, default, choices, option.help)
            console().print(options)


def _backend_flags(role: str, url: Optional[str], model: Optional[str], path: Optional[str]) -> dict[str, Any] | None:
    from llmrg_data.errors import InputError

    if url and path:
        raise InputError(None, f"--{role}-url and --{role}-path are exclusive: an HTTP server or a local folder")
    if url:
        if not model:
            raise InputError(None, f"--{role}-url needs --{role}-model (the model name the server serves)")
        return {"backend": "openai", "base_url": url, "model": model}
    if path:
        section: dict[str, Any] = {"backend": "hf", "path": path}
        if model:
            section["model"] = model
        return section
    if model:
        return {"model": model}
    return None


def run_command(
    method: str = typer.Argument(..., metavar="METHOD", help="Method name (see `llmrg-data methods`)."),
    data: Path = typer.Option(..., "--data", help="Prepared split (.parquet) to run on."),
    out: Path = typer.Option(..., "--out", help="Predictions file (.jsonl); OUT.meta.json is written beside it."),
    config: Optional[Path] = typer.Option(None, "--config", help="Run config (TOML); flags override it."),
    images: Optional[Path] = typer.Option(
        None, "--images", help="Folder image_path is relative to (default: recorded root, else beside the data)."
    ),
    set_: Optional[list[str]] = typer.Option(
        None, "--set", help="Config override KEY=VALUE, dotted, TOML values (e.g. options.max_candidates=16)."
    ),
    positions: Optional[str] = typer.Option(
        None, "--positions", help="llm-rg: 3D positions from 'lidar' (LiDAR cue), 'gt' (annotated centres) or 'none'."
    ),
    candidates: Optional[str] = typer.Option(
        None, "--candidates", help="llm-rg: candidates from 'data' or 'detector'."
    ),
    captions: Optional[str] = typer.Option(None, "--captions", help="llm-rg/boxes-captions-vlm: 'vlm' or 'none'."),
    box_format: Optional[str] = typer.Option(
        None, "--box-format", help="naive-vlm: qwen2-vl, qwen2.5-vl, gemini, xyxy-pixels, xyxy-normalized."
    ),
    fallback: Optional[str] = typer.Option(
        None, "--fallback", help="Box for failed answers: none, highest_score, largest."
    ),
    llm_url: Optional[str] = typer.Option(None, "--llm-url", help="LLM: OpenAI-compatible base URL (…/v1)."),
    llm_model: Optional[str] = typer.Option(None, "--llm-model", help="LLM: model name (server's, or a label)."),
    llm_path: Optional[str] = typer.Option(None, "--llm-path", help="LLM: local Hugging Face folder."),
    vlm_url: Optional[str] = typer.Option(None, "--vlm-url", help="VLM: OpenAI-compatible base URL (…/v1)."),
    vlm_model: Optional[str] = typer.Option(None, "--vlm-model", help="VLM: model name."),
    vlm_path: Optional[str] = typer.Option(None, "--vlm-path", help="VLM: local Hugging Face folder."),
    detector_path: Optional[str] = typer.Option(None, "--detector-path", help="Grounding DINO: local folder."),
    api_key_env: Optional[str] = typer.Option(
        None, "--api-key-env", help="Name of the environment variable holding the API key (HTTP backends)."
    ),
    concurrency: Optional[int] = typer.Option(None, "--concurrency", help="HTTP requests in flight per backend."),
    device: Optional[str] = typer.Option(None, "--device", help="Device for local models (cpu, cuda, cuda:1, mps)."),
    batch_size: Optional[int] = typer.Option(None, "--batch-size", help="Rows per method call and per fsync."),
    limit: Optional[int] = typer.Option(None, "--limit", help="Only the first N rows."),
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help="Caption/detection cache folder."),
    no_cache: bool = typer.Option(False, "--no-cache", help="Do not read or write the cache."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Start over instead of resuming."),
    engine: str = typer.Option(
        "local", "--engine", help="local (this process) or ray (a Ray actor pool; needs the ray extra)."
    ),
    address: Optional[str] = typer.Option(
        None, "--address", help="ray: the cluster to join (auto, or HOST:PORT); default: start a local Ray."
    ),
    workers: Optional[int] = typer.Option(None, "--workers", help="ray: actors, one model each (default: what fits)."),
    gpus_per_worker: Optional[float] = typer.Option(None, "--gpus-per-worker", help="ray: GPUs per actor (e.g. 1)."),
    cpus_per_worker: Optional[float] = typer.Option(None, "--cpus-per-worker", help="ray: CPUs per actor (default 1)."),
    json_out: bool = typer.Option(False, "--json", help="Print the summary as JSON on stdout."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Run METHOD over a prepared split; resumes an interrupted run of the same command."""
    import json

    from rich.markup import escape

    from llmrg_data.cli.common import console, err_console, warn
    from llmrg_data.errors import InputError
    from methods.config import load_config, merge, parse_overrides

    source = str(config) if config is not None else "command line"
    settings: dict[str, Any] = load_config(config) if config is not None else {}
    flags: dict[str, Any] = {}
    options: dict[str, Any] = {}
    if positions is not None:
        options["position_source"] = positions
    if candidates is not None:
        options["candidates"] = candidates
    if captions is not None:
        options["captions"] = captions
    if box_format is not None:
        options["box_format"] = box_format
    if options:
        flags["options"] = options
    for key, value in (
        ("fallback", fallback),
        ("batch_size", batch_size),
        ("limit", limit),
        ("images", None if images is None else str(images)),
        ("cache_dir", None if cache_dir is None else str(cache_dir)),
    ):
        if value is not None:
            flags[key] = value
    if no_cache:
        flags["cache_dir"] = ""
    for role, url, model, path in (
        ("llm", llm_url, llm_model, llm_path),
        ("vlm", vlm_url, vlm_model, vlm_path),
        ("detector", None, None, detector_path),
    ):
        section = _backend_flags(role, url, model, path)
        if section is not None:
            if "backend" in section and isinstance(settings.get(role), dict):
                settings[role] = {}  # a flag-given backend replaces the file's table
            flags[role] = section
    settings = merge(merge(settings, flags), parse_overrides(set_ or []))
    for role in ("llm", "vlm", "captioner", "detector"):
        section = settings.get(role)
        if not isinstance(section, dict):
            continue
        backend = section.get("backend", "openai" if "base_url" in section else "hf")
        if backend == "openai":
            if api_key_env is not None:
                section["api_key_env"] = api_key_env
            if concurrency is not None:
                section["concurrency"] = concurrency
        elif device is not None:
            section["device"] = device
    if concurrency is not None and concurrency < 1:
        raise InputError(None, f"--concurrency must be at least 1, got {concurrency}")

    from llmrg_data.cli.common import cli_flags, progress_by_name
    from methods.runner import RunInterrupted, run_method

    stopped_by, restore = _stop_on_signals()
    try:
        with cli_flags(RUN_FLAGS), contextlib.ExitStack() as stack:
            # the bar shows at the first written batch and stops with the run, before any message below
            by_name = stack.enter_context(progress_by_name(transient=False)) if not quiet and not json_out else None

            def show_progress(done: int, total: int) -> None:
                if by_name is not None:
                    by_name(method, done, total)

            summary = run_method(
                method,
                data,
                out,
                settings,
                on_progress=show_progress,
                overwrite=overwrite,
                warn=warn,
                config_source=source,
                engine=engine,
                address=address,
                workers=workers,
                gpus_per_worker=gpus_per_worker,
                cpus_per_worker=cpus_per_worker,
            )
    except KeyboardInterrupt as interrupt:
        saved = interrupt.summary.rows if isinstance(interrupt, RunInterrupted) else None
        what = f"{saved:,} rows saved in {out}" if saved is not None else f"stopped before writing to {out}"
        err_console().print(
            f"[bold yellow]interrupted:[/bold yellow] {escape(what)}; resume with: {escape(resume_command())}",
            highlight=False,
            soft_wrap=True,
        )
        raise typer.Exit(143 if stopped_by.get("signal") == "SIGTERM" else 130) from None
    finally:
        restore()
    if json_out:
        typer.echo(json.dumps(summary.to_dict(), indent=2))
    else:
        from llmrg_data.cli.summary import print_run_summary

        print_run_summary(console(), summary)
    if summary.repaired_bytes:
        err_console().print(f"resumed: cut off a partial last line ({summary.repaired_bytes} bytes)", highlight=False)
    for line in summary.alerts():
        err_console().print(f"[bold red]attention:[/bold red] {escape(line)}", highlight=False, soft_wrap=True)
    if summary.all_failed:
        raise typer.Exit(1)


def _stop_on_signals() -> tuple[dict[str, str], Any]:
    """SIGINT and SIGTERM raise KeyboardInterrupt during the run, also where the shell started the
    process with SIGINT ignored (``nohup ... &``). Returns a dict that will name the signal that
    came, and a function that puts the previous handlers back."""
    import signal
    import threading

    received: dict[str, str] = {}
    if threading.current_thread() is not threading.main_thread():  # handlers can only be set there
        return received, lambda: None

    def stop(signum: int, frame: Any) -> None:
        received["signal"] = signal.Signals(signum).name
        raise KeyboardInterrupt

    previous = {signum: signal.signal(signum, stop) for signum in (signal.SIGINT, signal.SIGTERM)}

    def restore() -> None:
        for signum, handler in previous.items():
            signal.signal(signum, handler)

    return received, restore


def resume_command() -> str:
    """The command line of this process without ``--overwrite``: what resumes the run."""
    import shlex
    import sys

    program = Path(sys.argv[0]).name
    head = ["llmrg-data"] if program in ("llmrg-data", "llmrg-data.exe") else [sys.executable, "-m", "llmrg_data.cli"]
    return shlex.join(head + [arg for arg in sys.argv[1:] if arg != "--overwrite"])
