"""``llmrg-data cache ls`` and ``cache prune``: thin wrappers over :mod:`methods.cache`."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from llmrg_data.cli.common import PlainUsageCommand, examples

# What runs use when their config says cache_dir = "auto" and OUT is in the working directory.
DEFAULT_CACHE_DIR = Path(".llmrg-cache")

cache_app = typer.Typer(
    help="See and clear the caption/detection cache, by role and model identity.",
    no_args_is_help=True,
    epilog=examples(
        "llmrg-data cache ls --cache-dir runs/.llmrg-cache",
        "llmrg-data cache prune --cache-dir runs/.llmrg-cache --role detector --older-than 30",
    ),
)

_CACHE_DIR_HELP = "The cache folder (a run's default: .llmrg-cache beside its --out file)."


def register(app: typer.Typer) -> None:
    """Add the ``cache`` group to the main app."""
    app.add_typer(cache_app, name="cache", rich_help_panel="Methods")


def _size(n: int) -> str:
    """A byte count for people: 512 B, 3.4 KB, 1.2 MB, 2.0 GB."""
    value = float(n)
    for unit in ("B", "KB", "MB"):
        if value < 1024:
            return f"{value:,.0f} B" if unit == "B" else f"{value:,.1f} {unit}"
        value /= 1024
    return f"{value:,.1f} GB"


@cache_app.command("ls", cls=PlainUsageCommand, epilog=examples("llmrg-data cache ls --cache-dir runs/.llmrg-cache"))
def cache_ls_command(
    cache_dir: Path = typer.Option(DEFAULT_CACHE_DIR, "--cache-dir", help=_CACHE_DIR_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print the listing as JSON."),
) -> None:
    """List the cache's entries grouped by role and model identity: count, size, last used."""
    import json

    from llmrg_data.cli.common import console, warn
    from methods.cache import cache_listing, identity_summary

    listing = cache_listing(cache_dir)
    if as_json:
        typer.echo(json.dumps(listing, indent=2))
        return
    out = console()
    for group in listing["groups"]:
        out.print(
            f"{group['role']} {group['kind']}, identity {group['identity']}: {group['entries']:,} entries, "
            f"{_size(group['bytes'])}, last used {group['last_used']}\n  {identity_summary(group['model'])}",
            highlight=False,
            markup=False,
            soft_wrap=True,
        )
    if not listing["groups"]:
        out.print(f"{cache_dir}: no entries", highlight=False, markup=False, soft_wrap=True)
    if listing["old_format_entries"]:
        warn(
            f"{listing['old_format_entries']:,} entries in the old format (keyed without the model identity, "
            "never read): `llmrg-data cache prune --all` removes them"
        )


@cache_app.command(
    "prune",
    cls=PlainUsageCommand,
    epilog=examples(
        "llmrg-data cache prune --cache-dir runs/.llmrg-cache --all",
        "llmrg-data cache prune --identity 3f9a0c1d2e4b --older-than 7",
    ),
)
def cache_prune_command(
    cache_dir: Path = typer.Option(DEFAULT_CACHE_DIR, "--cache-dir", help=_CACHE_DIR_HELP),
    everything: bool = typer.Option(False, "--all", help="Remove every entry."),
    role: Optional[str] = typer.Option(
        None, "--role", help="Only entries written by this role (llm, vlm, captioner, detector)."
    ),
    older_than: Optional[float] = typer.Option(
        None, "--older-than", metavar="DAYS", help="Only entries last used more than DAYS ago."
    ),
    identity: Optional[str] = typer.Option(
        None, "--identity", metavar="KEY", help="Only entries of this model identity (see cache ls)."
    ),
) -> None:
    """Remove cache entries: all of them, or those matching every filter given."""
    from llmrg_data.cli.common import console
    from methods.cache import prune_cache

    removed = prune_cache(cache_dir, role=role, older_than_days=older_than, identity=identity, everything=everything)
    console().print(
        f"{cache_dir}: removed {removed['entries']:,} entries ({_size(removed['bytes'])})",
        highlight=False,
        markup=False,
        soft_wrap=True,
    )
