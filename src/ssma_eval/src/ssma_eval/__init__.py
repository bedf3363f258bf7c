"""SSMA evaluation: run summaries, stuck detection, rviz snapshots and the `ssma` CLI."""
