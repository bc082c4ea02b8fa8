"""``python -m llmrg_data.cli``: the ``llmrg-data`` console script."""

from llmrg_data.cli.main import main

main()
