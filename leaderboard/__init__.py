"""leaderboard: see README.md."""
