"""``llmrg-data serve``: an evaluation server for a board, with hidden labels, team tokens and limits.

    settings = ServeSettings(board=Path("board"), data=Path("prepared/talk2car"), store=..., db_url=...)
    app = create_app(settings)            # FastAPI: the API, / (the board page) and /submit (the form)
    run_worker(settings, open_database(settings.db_url))     # scores queued uploads, publishes

One room per concept: :mod:`~leaderboard.serve.db` (tables, engine, migration check; Alembic
migrations in ``migrations/``), :mod:`~leaderboard.serve.tokens`, :mod:`~leaderboard.serve.limits`,
:mod:`~leaderboard.serve.uploads` (streamed multipart), :mod:`~leaderboard.serve.submissions`,
:mod:`~leaderboard.serve.queue` (jobs with a lease), :mod:`~leaderboard.serve.worker`,
:mod:`~leaderboard.serve.hidden` (what a result may show), :mod:`~leaderboard.serve.app` (the API),
:mod:`~leaderboard.serve.page` (the pages), :mod:`~leaderboard.serve.admin`,
:mod:`~leaderboard.serve.audit_log`, :mod:`~leaderboard.serve.client` (``llmrg-data submit``),
:mod:`~leaderboard.serve.process` (the server with its worker process). It scores with the
leaderboard's own door to the scorer and builds the page with the leaderboard's own build; it
never imports ``methods``, and nothing but the CLI imports it. docs/serving.md has the rules.
"""
