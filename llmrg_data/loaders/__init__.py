"""Loaders: turn a dataset's own files into the shared schema (:mod:`llmrg_data.schema`)."""
