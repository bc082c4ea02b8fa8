"""How the browser tests start Debian's headless Chromium: no GPU, no sandbox (CI runs as root), and none of
the background connections this machine's closed network refuses. Each test adds its own --user-data-dir.
For the selenium tests; test_leaderboard_browser.py drives Chromium's DevTools port with flags of its own."""

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
)
