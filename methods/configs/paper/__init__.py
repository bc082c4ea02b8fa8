"""The paper's rows as run configs, loadable by name (``--config paper/llm-rg``)."""
