"""Analysis results checked on the nodes over real DDS."""
