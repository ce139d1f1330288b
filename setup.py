"""Setup for the pendulum3d_ros ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'pendulum3d_ros'
INSTALL_REQUIRES = ['numpy', 'scipy', 'PyYAML', 'mcap', 'mcap-ros2-support', 'zstandard',
                    'matplotlib', 'tqdm']
EXTRAS = {
    # ROS 2 Jazzy from PyPI wheels, for `pendulum3d run`, `param`, `bag play`, the nodes; on a
    # Jazzy install they come from /opt/ros/jazzy instead.
    'ros': ['ros-jazzy-rclpy', 'ros-jazzy-rmw-fastrtps-cpp', 'ros-jazzy-rcl-interfaces',
            'ros-jazzy-std-msgs', 'ros-jazzy-geometry-msgs', 'ros-jazzy-nav-msgs',
            'ros-jazzy-trajectory-msgs', 'ros-jazzy-rosgraph-msgs',
            'ros-jazzy-visualization-msgs', 'ros-jazzy-diagnostic-msgs'],
    'live': ['foxglove-sdk'],                   # `pendulum3d run --foxglove`
    'animate': ['imageio-ffmpeg'],              # `pendulum3d bag animate` to MP4
    'cluster': ['dask', 'distributed'],         # `pendulum3d study --scheduler`
}

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['pendulum3d_ros', 'pendulum3d_ros.*']),
    package_data={'pendulum3d_ros.ros': ['loopback_profile.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/foxglove', glob('foxglove/*.json')),
    ],
    # The Jazzy wheels exist for 3.10-3.13; the pip path's pinned set is a 3.11 freeze.
    python_requires='>=3.10',
    # What `pip install .` brings: every command but those of the extras below. Unpinned (the
    # tested versions are requirements.txt's and constraints.txt's); a colcon build installs
    # none of them (package.xml's keys, through rosdep, do; README: the pip-only ones).
    install_requires=INSTALL_REQUIRES,
    extras_require={**EXTRAS, 'all': sorted({d for ds in EXTRAS.values() for d in ds})},
    zip_safe=True,
    author='pendulum3d_ros maintainers',
    author_email='maintainers@pendulum3d-ros.org',
    maintainer='pendulum3d_ros maintainers',
    maintainer_email='maintainers@pendulum3d-ros.org',
    url='https://github.com/pendulum3d-ros/pendulum3d_ros',
    description='3D pendulum under predefined-time global sliding mode control, over ROS 2.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'pendulum3d = pendulum3d_ros.cli.main:main',
            'plant = pendulum3d_ros.ros.nodes.plant:main',
            'controller = pendulum3d_ros.ros.nodes.controller:main',
            'reference = pendulum3d_ros.ros.nodes.reference:main',
            'recorder = pendulum3d_ros.ros.nodes.recorder:main',
            'composed = pendulum3d_ros.ros.nodes.composed:main',
            'viz = pendulum3d_ros.ros.nodes.viz:main',
        ],
    },
)
