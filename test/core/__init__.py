"""Tests of pendulum3d_ros.core: the paper's model, offline."""
