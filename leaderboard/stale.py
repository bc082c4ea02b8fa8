"""Why a board's stored results are out of date (shown on the page, and an error with ``--fail-on-stale``).

by_entry, lines = find_stale(load_board("board"))   # {entry id: [reasons]}, [every line]
"""

from __future__ import annotations

from leaderboard.records import Board
from leaderboard.sources import described_ref, recorded_data_file
from llmrg_data.fileio import sha256_file


def find_stale(board: Board, check_data_files: bool = True) -> tuple[dict[str, list[str]], list[str]]:
    """Why stored results are out of date: ``({entry id: [reasons]}, [every line, for the build summary])``.

    A result is stale when its scorer or taxonomy version differs from the installed scorer's, when
    its predictions sha256 no longer matches the copied file, when entries of one split were scored
    on different data, or (``check_data_files``) when the recorded data file now has another sha256.
    A split's comparison is stale when it is missing or covers other entries or file versions.
    """
    from leaderboard.evaluator_calls import current_taxonomy, current_versions

    versions = current_versions()
    by_entry: dict[str, list[str]] = {}
    lines: list[str] = []

    def flag(entry_id: str | None, reason: str) -> None:
        if entry_id is not None:
            by_entry.setdefault(entry_id, []).append(reason)
        lines.append(f"{entry_id}: {reason}" if entry_id else reason)

    data_sha: dict[tuple[str, str], dict[str, list[str]]] = {}
    hashed: dict[str, str] = {}
    for entry in board.entries:
        if entry.is_reported:
            continue
        path = entry.predictions_path
        if path is None:
            flag(entry.id, f"predictions not found at {entry.predictions_source}: rescore needs them")
        elif sha256_file(path) != entry.predictions_sha256:
            flag(entry.id, "predictions file changed since it was added (sha256 differs from entry.json)")
        for pair, result in entry.results.items():
            prov = result.get("provenance") or {}
            where = f"{pair[0]} {pair[1]}"
            scorer = str(prov.get("scorer_version"))
            if scorer != versions["scorer_version"]:
                flag(entry.id, f"{where} scored by scorer {scorer}, installed {versions['scorer_version']}")
            file = recorded_data_file(board.path, result) if check_data_files else None
            taxonomy, installed = str(result.get("taxonomy_version")), current_taxonomy(pair[0], file)
            if taxonomy != installed:
                flag(entry.id, f"{where} tagged with taxonomy {taxonomy}, installed {installed}")
            if prov.get("predictions_sha256") and prov.get("predictions_sha256") != entry.predictions_sha256:
                flag(entry.id, f"{where} result was computed from other predictions")
            sha = str(prov.get("data_sha256"))
            data_sha.setdefault(pair, {}).setdefault(sha, []).append(entry.id)
            if file is not None:
                current = hashed.get(str(file)) or sha256_file(file)
                hashed[str(file)] = current
                if current != sha:
                    flag(entry.id, f"{where} data file {described_ref(prov.get('data_file'))} changed since scoring")
    for pair, groups in sorted(data_sha.items()):
        if len(groups) > 1:
            detail = "; ".join(f"{sha[:12]}…: {', '.join(ids)}" for sha, ids in groups.items())
            flag(None, f"{pair[0]} {pair[1]}: entries were scored on different data ({detail})")
        members = {e.id: e.predictions_sha256 for e in board.entries if not e.is_reported and pair in e.results}
        stored = board.comparisons.get(pair)
        if len(members) < 2:
            continue
        if stored is None:
            flag(None, f"{pair[0]} {pair[1]}: no paired comparison stored (ranks fall back to accuracy order)")
        elif stored.get("entries") != dict(sorted(members.items())):
            flag(None, f"{pair[0]} {pair[1]}: the stored paired comparison covers other entries or predictions")
        elif str(stored.get("scorer_version")) != versions["scorer_version"]:
            flag(None, f"{pair[0]} {pair[1]}: paired comparison from scorer {stored.get('scorer_version')}")
    return by_entry, lines
