"""Run configs shipped with the package: ``paper/*.toml``, one per row of the paper's tables (docs/methods.md)."""
