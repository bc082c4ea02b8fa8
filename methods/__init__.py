"""methods: see README.md."""
