"""The harness: scenes, effects, runs, extraction of common quantities, reports and the CLI."""
