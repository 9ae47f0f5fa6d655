"""Whole jobs a user starts: plan, create the run folder, fly, report (what the CLI and a service call)."""
