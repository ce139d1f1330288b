"""Commands that start nodes over real DDS."""
