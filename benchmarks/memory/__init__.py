"""How much memory the running set, the recorder and its bag writer hold over time."""
