"""The command line as a user meets it: help, version, and no heavy imports on start-up."""

from __future__ import annotations

import json
import subprocess
import sys

import llmrg_data

HEAVY = ("torch", "transformers", "datasets", "matplotlib", "nuscenes", "pandas")


def test_help_lists_commands(cli) -> None:
    result = cli("--help")
    assert result.code == 0
    for command in ("prepare", "demo"):
        assert command in result.stdout


def test_version(cli) -> None:
    result = cli("--version")
    assert result.code == 0 and result.stdout.strip() == f"llmrg-data {llmrg_data.__version__}"


def test_cli_start_up_imports_nothing_heavy() -> None:
    code = (
        "import sys, json; import llmrg_data.cli.main; "
        f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({list(HEAVY)!r}))))"
    )
    loaded = json.loads(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout)
    assert loaded == []


def test_prepare_imports_no_model_libraries(tmp_path) -> None:
    from llmrg_data.demo import generate_demo_talk2car

    root = generate_demo_talk2car(tmp_path / "t2c", n_frames=3)
    code = (
        "import sys, json; from llmrg_data.cli.main import main; sys.argv = ['llmrg-data', 'prepare', 'talk2car', "
        f"'--root', {str(root)!r}, '--out', {str(tmp_path / 'out')!r}]\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'transformers', 'datasets', 'matplotlib'})))"
    )
    output = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert json.loads(output.strip().splitlines()[-1]) == []
    assert (tmp_path / "out" / "talk2car" / "val.parquet").is_file()


def _console_script(args: list[str], prologue: str = "") -> subprocess.CompletedProcess[str]:
    """Run the console script's entry (``main``) in a subprocess."""
    code = (
        f"import sys\n{prologue}\nsys.argv = ['llmrg-data', *{args!r}]\nfrom llmrg_data.cli.main import main\nmain()\n"
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_console_script_flushes_writes_and_exits_with_the_status(tmp_path) -> None:
    from llmrg_data.demo import generate_demo_talk2car

    root = generate_demo_talk2car(tmp_path / "t2c", n_frames=4)
    done = _console_script(["prepare", "talk2car", "--root", str(root), "--out", str(tmp_path / "out")])
    assert done.returncode == 0, done.stderr
    data = tmp_path / "out" / "talk2car" / "val.parquet"
    assert data.is_file() and "val" in done.stdout  # the summary table reached the pipe
    bad = _console_script(["score", str(tmp_path / "missing.jsonl"), "--data", str(data)])
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'missing.jsonl'}: file not found"
    ]
    usage = _console_script(["score"])
    assert usage.returncode == 2 and "Missing argument" in usage.stderr


def test_console_script_with_stdout_or_stderr_closed() -> None:
    for closed in ("stdout", "stderr"):
        done = _console_script(["--version"], f"sys.{closed} = None  # what Python sets when the descriptor is closed")
        assert done.returncode == 0 and "Traceback" not in done.stderr, (closed, done.stderr)


def test_console_script_prints_a_system_exit_message_like_the_interpreter() -> None:
    stub = "import llmrg_data.cli.main as entry\nentry.main = lambda: sys.exit('stopped: no GPU')"
    done = _console_script(["score"], stub)
    assert done.returncode == 1 and done.stderr == "stopped: no GPU\n"
