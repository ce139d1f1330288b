"""One-off experiments behind a decision record (doc/decisions/), which names the command."""
