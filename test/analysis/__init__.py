"""Tests of pendulum3d_ros.analysis: figures, metrics, studies, offline."""
