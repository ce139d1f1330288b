"""Run metrics and the paper's figures from recordings alone (core, plumbing and bag only)."""
