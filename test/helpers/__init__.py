"""What several test modules share, one module a job (test/ is on pytest's pythonpath)."""
