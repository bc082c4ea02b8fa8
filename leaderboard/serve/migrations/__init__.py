"""Alembic migrations of the server's database (``llmrg-data serve --upgrade-db``)."""
