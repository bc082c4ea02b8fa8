"""Plain object names for dataset categories, and the categories an expression names.

The vocabulary is :mod:`llmrg_data.categories`, shared with the scorer.
"""

from llmrg_data.categories import GROUP_WORDS, category_group, display_name, mentioned_groups, mentioned_labels

__all__ = ["GROUP_WORDS", "category_group", "display_name", "mentioned_groups", "mentioned_labels"]
