"""``fm2gcs``: argument parsing only, each command a thin call into the library; benchmarks beside it."""
