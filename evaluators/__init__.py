"""evaluators: see README.md."""
