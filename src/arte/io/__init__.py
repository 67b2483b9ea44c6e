"""Readers and writers of files that outlive a run (recorded logs, visualisation logs)."""
