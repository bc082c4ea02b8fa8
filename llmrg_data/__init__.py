"""llmrg-data: referring-expression grounding data, methods, scoring and leaderboards.

import llmrg_data
rows = llmrg_data.load("prepared/", split="val")   # pandas DataFrame, one row per expression
table = llmrg_data.load_table("prepared/talk2car/val.parquet")  # pyarrow Table
"""

from __future__ import annotations

from llmrg_data.api import load, load_table, resolve_split_path
from llmrg_data.version import __version__

__all__ = ["__version__", "load", "load_table", "resolve_split_path"]
