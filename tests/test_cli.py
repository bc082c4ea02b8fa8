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
