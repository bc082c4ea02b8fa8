"""The ``llmrg-data`` command line: thin wrappers over library functions."""
