"""Running a method over a prepared split: resumable predictions, run metadata, a summary.

    from methods import run_method
    summary = run_method("largest", "prepared/talk2car/val.parquet", "runs/largest.jsonl")
    summary = run_method("llm-wrapper", data, "runs/wrapper.jsonl",
                         config={"llm": {"backend": "openai", "base_url": url, "model": "gemma"}})
    summary.rows, summary.errors, summary.fallbacks, summary.cache, summary.calls

Writes ``OUT`` (JSON Lines, one object per row: ``sample_id``, ``box``, the optional keys of
the predictions contract, and how the row came about: ``parse``, ``prompt_sha256``, the
candidates ``shown``) and ``OUT.meta.json`` beside it (method, version, models, the resolved
config, prompt hashes, each backend's record -- weights sha256, chat template, structured-output
mode and downgrade, token counts, versions, device -- the environment, data sha256, summary).
Started again with the same arguments after a crash or kill -9, it continues where it stopped; a
different method, data file, config, model identity (weights sha256, served model, fingerprint:
:mod:`methods.identity`) or prompt template is refused unless ``overwrite=True`` (the message names
each key that differs, old and new); ``meta.json`` keeps a record of every session. A method that chooses among candidates is refused before any work on
data that has none. Ctrl-C raises :class:`RunInterrupted` carrying the summary of what was saved.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from llmrg_data import __version__
from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file, sidecar_path
from llmrg_data.schema import read_table
from methods.backends.base import BackendFatalError, CallCounter
from methods.backends.factory import build_backends, close_backends
from methods.base import Method
from methods.cache import DiskCache
from methods.config import comparable, resolve_config
from methods.context import make_context
from methods.identity import MixedModelsError
from methods.images import ImageStore, check_images, resolve_image_root
from methods.output import PredictionLog, read_run_meta
from methods.prompting import PromptStore
from methods.records import ROLES, Prediction, check_batch
from methods.registry import load_method
from methods.run_summary import RunInterrupted, RunSummary, count_records  # noqa: F401 - re-exported
from methods.runmeta import (
    backend_records,
    close_session,
    config_differences,
    earlier_sessions,
    environment,
    now,
    open_session,
    resume_differences,
    sent_records,
    token_totals,
    write_meta,
)

ProgressCallback = Callable[[int, int], None]


def check_candidates(method: type[Method], options: Mapping[str, Any], table: Any, total: int, data: Path) -> None:
    """Refuse, before any work, a method that chooses among candidates on data that has none."""
    if not method.needs_candidates(options) or total == 0:
        return
    import pyarrow.compute as pc

    lengths = pc.list_value_length(table.column("candidates").slice(0, total))
    if int(pc.sum(pc.fill_null(lengths, 0)).as_py() or 0) > 0:
        return
    raise InputError(
        data,
        f"no row has candidates, and {method.name} chooses among them: prepare the data with candidates "
        "(`llmrg-data prepare talk2car --proposals FILE`, or ground-truth objects), or find boxes with a "
        "detector (llm-rg: options.candidates='detector' with a [detector] backend)",
    )


def check_same_models(
    out: Path, previous: Mapping[str, Any], identity: Mapping[str, Mapping[str, Any]], prompt_hashes: Mapping[str, str]
) -> None:
    """Refuse a resume whose models or prompt templates differ from the file's, naming each difference."""
    differences = resume_differences(previous, identity, prompt_hashes)
    if differences:
        raise MixedModelsError(
            out, f"resume with a different model: {'; '.join(differences)} (pass overwrite=True to start over)"
        )


def run_method(
    name: str,
    data: str | Path,
    out: str | Path,
    config: Mapping[str, Any] | None = None,
    *,
    backends: Mapping[str, Any] | None = None,
    overwrite: bool = False,
    on_progress: ProgressCallback | None = None,
    warn: Callable[[str], None] | None = None,
    config_source: str = "config",
    engine: str = "local",
    address: str | None = None,
    workers: int | None = None,
    gpus_per_worker: float | None = None,
    cpus_per_worker: float | None = None,
) -> RunSummary:
    """Run method ``name`` on the prepared Parquet ``data``, writing predictions to ``out`` (.jsonl).

    ``config`` is the run config as a dict (the TOML layout, see :mod:`methods.config`);
    ``backends`` may hand in ready backend objects by role (``llm``, ``vlm``, ``detector``),
    which then need no config table. ``engine="ray"`` runs the batches on a Ray actor pool
    (:mod:`methods.engine_ray`; ``address``, ``workers``, ``gpus_per_worker``, ``cpus_per_worker``).
    Returns the :class:`RunSummary`.
    """
    started = time.perf_counter()
    warn = warn or (lambda message: None)
    from methods.engine_ray import engine_for

    scale_out = engine_for(engine, address, workers, gpus_per_worker, cpus_per_worker, backends, warn)
    method_cls = load_method(name)
    config = dict(config or {})
    if backends:  # roles handed in need no table in the config
        for role, backend in backends.items():
            if role in ROLES and role not in config:
                config[role] = {"backend": "hf", "path": f"<in-process {getattr(backend, 'name', role)}>"}
    resolved = resolve_config(method_cls, config, config_source)
    for role in ROLES:
        if backends and role in backends and role in resolved:
            resolved[role] = {"backend": "in-process", "model": str(getattr(backends[role], "name", role))}
    out = Path(out)
    if out.suffix != ".jsonl":
        raise InputError(out, "predictions are written as JSON Lines: the output file must end in .jsonl")
    meta_path = sidecar_path(out)
    data = Path(data)
    table, provenance = read_table(data)
    data_sha = sha256_file(data)
    all_ids = table.column("sample_id").to_pylist()
    total = len(all_ids) if resolved["limit"] is None else min(resolved["limit"], len(all_ids))

    # -- resume or start over ----------------------------------------------------------------
    previous: dict[str, Any] = {}
    if not overwrite and out.exists():
        previous = read_run_meta(out, "pass overwrite=True to start over")
        if previous.get("method") != name:
            raise InputError(
                out, f"holds a run of {previous.get('method')!r}, not {name!r}: pass overwrite=True to replace it"
            )
        if previous.get("data_sha256") != data_sha:
            raise InputError(out, f"was written for other data than {data}: pass overwrite=True to replace it")
        differences = config_differences(comparable(previous.get("config") or {}), comparable(resolved))
        if differences:
            raise InputError(
                out, f"was written with another config ({'; '.join(differences)}): pass overwrite=True to start over"
            )
    log = PredictionLog(out)
    existing = [] if overwrite else log.read_existing()
    done = {record["sample_id"] for record in existing}
    known = set(all_ids)
    stray = sorted(done - known)
    if stray:
        raise InputError(out, f"has {len(stray)} rows not in {data} (e.g. {stray[0]!r}): pass overwrite=True")

    check_candidates(method_cls, resolved["options"], table, total, data)
    chosen_ids = all_ids[:total]
    pending_index = [i for i, sample_id in enumerate(chosen_ids) if sample_id not in done]
    resumed = len(chosen_ids) - len(pending_index)

    # -- context ------------------------------------------------------------------------------
    options = resolved["options"]
    images = None
    cache: DiskCache | None = None
    try:
        if method_cls.needs_images(options) and pending_index:
            image_rows = table.select(["sample_id", "image_path"]).to_pylist()
            pending_rows = [image_rows[i] for i in pending_index]
            root = resolve_image_root(data, pending_rows, resolved["images"], provenance)
            check_images(root, pending_rows)
            images = ImageStore(root)
            resolved_images = str(root)
        else:
            resolved_images = resolved["images"]
        prompts = PromptStore(resolved["prompts"])
        for prompt_name in method_cls.prompt_names(options):
            prompts.get(prompt_name)
        if resolved["cache_dir"] == "auto":
            resolved["cache_dir"] = str(out.parent / ".llmrg-cache")
        cache = DiskCache(resolved["cache_dir"])
        counter = CallCounter()
        built = build_backends(method_cls, resolved, backends, warn) if pending_index and not scale_out else {}
        if scale_out and pending_index:  # connect and check the cluster before anything is written
            scale_out.connect(resolved)
    except BaseException:
        if scale_out:
            scale_out.close()
        if cache is not None:
            cache.close()
        raise
    resolved["images"] = resolved_images
    context = make_context(resolved, built, images, cache, prompts, counter, warn)
    models = {role: context.model_name(role) for role in built} or dict(previous.get("models") or {})
    for role in method_cls.roles(options):
        models.setdefault(role, str((resolved.get(role) or {}).get("model") or (resolved.get(role) or {}).get("path")))

    summary = RunSummary(method=name, out=out, meta=meta_path, total=total, resumed_rows=resumed, models=models)
    summary.repaired_bytes = log.repaired_bytes
    meta: dict[str, Any] = {
        "method": name,
        "method_version": method_cls.version,
        "models": models,
        "config": resolved,
        "prompt_hashes": prompts.hashes(),
        "prompt_files": prompts.sources(),
        "date": now(),
        "started": previous.get("started") or now(),
        "sessions": [*earlier_sessions(previous, len(existing)), open_session()],
        "toolkit_version": __version__,
        "data_sha256": data_sha,
        "data_file": str(data),
        "environment": environment(),
        "backends": previous.get("backends") or {},
        "sent": previous.get("sent") or {},
        "structured_output": previous.get("structured_output") or {},
        "status": "running",
        "summary": previous.get("summary"),
        "engine": scale_out.describe() if scale_out else {"name": "local", "workers": 1},
    }
    if overwrite:  # only now that everything is set up: a bad config leaves the old run in place
        out.unlink(missing_ok=True)
    session = meta["sessions"][-1]
    write_meta(meta_path, meta)
    log.open()
    refused: MixedModelsError | None = None

    # -- the loop -----------------------------------------------------------------------------
    records = list(existing)
    pipeline = 2 if method_cls.thread_safe and all(getattr(b, "thread_safe", False) for b in built.values()) else 1
    pool = (
        ThreadPoolExecutor(max_workers=pipeline, thread_name_prefix="llmrg-batch")
        if pipeline > 1 and not scale_out
        else None
    )
    in_flight: deque[tuple[list[dict[str, Any]], Future[list[Prediction]]]] = deque()
    try:
        method = method_cls(context) if not scale_out else None
        batch_size = resolved["batch_size"]

        def write(predictions: list[Prediction]) -> None:
            if not summary.new_rows:
                # The models' identities, known now (an HTTP server's served model and fingerprint come with
                # its first reply, Ray workers' with their first batch), compared with the file's before a row is written.
                session["identity"] = scale_out.identity() if scale_out else context.identities()
                if previous:
                    check_same_models(out, previous, session["identity"], prompts.hashes())
                write_meta(meta_path, meta)  # so a session killed from here on is still known by its models
            batch_records = [prediction.to_dict() for prediction in predictions]
            log.append(batch_records)
            records.extend(batch_records)
            summary.new_rows += len(batch_records)
            if on_progress is not None:
                on_progress(resumed + summary.new_rows, total)

        def finish(rows: list[dict[str, Any]], predictions: list[Prediction]) -> None:
            check_batch(name, rows, predictions)
            write(predictions)

        try:
            if scale_out:
                if pending_index:
                    scale_out.run(method_cls, table, pending_index, context, write)
            else:
                assert method is not None  # built whenever the run is local
                for start in range(0, len(pending_index), batch_size):
                    rows = table.take(pending_index[start : start + batch_size]).to_pylist()
                    if pool is None:
                        finish(rows, method.predict_batch(rows))
                        continue
                    # Up to `pipeline` batches in flight (thread-safe method and backends), written in order.
                    in_flight.append((rows, pool.submit(method.predict_batch, rows)))
                    while len(in_flight) >= pipeline or (in_flight and in_flight[0][1].done()):
                        done_rows, future = in_flight.popleft()
                        finish(done_rows, future.result())
            while in_flight:
                done_rows, future = in_flight.popleft()
                finish(done_rows, future.result())
        except BackendFatalError as error:
            raise InputError(
                None,
                f"{name}: the backend stopped the run after {resumed + summary.new_rows} rows "
                f"(run the same command again to resume): {error}",
            ) from None
        except KeyboardInterrupt:
            summary.interrupted = True
        except MixedModelsError as error:  # found at the first batch, before it was written
            refused = error
    finally:
        if pool is not None:
            for _, future in in_flight:
                future.cancel()
            # Interrupted: do not wait for the batch in flight (its rows are not written anyway).
            pool.shutdown(wait=not summary.interrupted, cancel_futures=summary.interrupted)
        log.close()
        if scale_out:
            scale_out.close()
            models.update(scale_out.models)
            meta["engine"] = scale_out.describe()
        if summary.interrupted:  # the signal may have come between a block's write and its count
            records = PredictionLog(out).read_existing()
            summary.new_rows = len(records) - resumed
        records_by_role = backend_records(built) if built else {}
        close_backends(built, backends)
        count_records(summary, records)
        summary.tokens = token_totals(records_by_role)
        summary.downgrades = {
            role: f"HTTP {r['downgrade']['status']}: {r['downgrade']['message']}"
            for role, r in records_by_role.items()
            if isinstance(r.get("downgrade"), dict)
        }
        summary.cache = cache.stats()
        summary.calls = dict(sorted(counter.calls.items()))
        summary.call_failures = dict(sorted(counter.failures.items()))
        summary.seconds = time.perf_counter() - started
        cache.close()
        meta["prompt_hashes"] = prompts.hashes()
        meta["prompt_files"] = prompts.sources()
        meta["date"] = now()
        if records_by_role:
            meta["backends"] = records_by_role
            meta["sent"] = sent_records(records_by_role, records[len(existing) :])
            meta["structured_output"] = {role: sent["structured_output"] for role, sent in meta["sent"].items()}
            meta["chat_templates"] = {
                role: r["chat_template"] for role, r in records_by_role.items() if "chat_template" in r
            }
        summary.engine = {k: meta["engine"][k] for k in ("name", "workers", "hosts", "address") if k in meta["engine"]}
        meta["status"] = "complete" if resumed + summary.new_rows >= total else "incomplete"
        summary.complete = meta["status"] == "complete"
        meta["summary"] = summary.to_dict()
        close_session(session, summary.new_rows, records_by_role)
        if records_by_role:
            session["sent"] = meta["sent"]  # what this session sent (the top-level key: the latest session's)
        if not summary.new_rows:  # a session is kept only where it wrote rows
            meta["sessions"].remove(session)
        # refused before this session wrote a row: the file's metadata stays as it was
        write_meta(meta_path, previous if refused is not None and previous and not summary.new_rows else meta)
    if refused is not None:
        raise refused
    if summary.interrupted:
        raise RunInterrupted(summary)
    return summary
