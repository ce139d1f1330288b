"""Tests of pendulum3d_ros.bag: MCAP bags written, read, converted, offline."""
