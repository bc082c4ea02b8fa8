"""``python -m llmrg_data.cli``: the ``llmrg-data`` console script."""

from llmrg_data.cli.launch import run

run()
