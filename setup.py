"""ament_python / pip packaging of floating_bridge_twin.

``msg_config/`` and ``bags/`` go to ``<prefix>/share/floating_bridge_twin/`` as
data_files (the ROS layout: colcon, ``ros2 run`` and ``pip install`` all put them
there); ``core.config.config_dir()`` finds them from the package's own location.
"""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'floating_bridge_twin'

#: Runtime dependencies as ranges that admit the pins of requirements.txt (which is
#: what `make` installs and the tests run on; test/test_install.py holds the two
#: equal). The ros-* wheels of one ROS 2 distribution are built against each other
#: and Jazzy's are on PyPI under the same names, so their ranges stay on Kilted's
#: releases (`~=X.Y.Z`: patch updates, as the wheels require their own siblings).
INSTALL_REQUIRES = [
    'numpy>=2.0,<3',
    'scipy>=1.13,<2',
    'numba>=0.60,<1',
    'PyYAML>=6.0,<7',
    'matplotlib>=3.8,<4',
    'mcap>=1.2,<2',
    'mcap-ros2-support>=0.5,<1',
    'zstandard>=0.21',                 # imported by io/bag_input (also a dependency of mcap)
    'rosbags>=0.10,<1',
    'rerun-sdk>=0.41,<1',
    'tqdm>=4.66,<5',
    'threadpoolctl>=3.1,<4',           # one BLAS thread for the bem realisation's fit (core/radiation)
    'dask>=2024.8',                    # analysis/dask_backend (sweeps on a cluster)
    'distributed>=2024.8',
    'ros-rclpy[fastrtps]~=9.1.2',
    'ros-std-msgs~=5.5.1',
    'ros-geometry-msgs~=5.5.1',
    'ros-sensor-msgs~=5.5.1',           # sensor_msgs/Imu of the pontoon-sensor contract
    'ros-diagnostic-msgs~=5.5.1',
    'ros-visualization-msgs~=5.5.1',
    'ros-builtin-interfaces~=2.3.0',
    'ros-rcl-interfaces~=2.3.0',
    'ros-rosgraph-msgs~=2.3.0',
    'ros-ament-index-python~=1.11.0',
    'ros-std-srvs~=5.5.1',
    'ros-lifecycle-msgs~=2.3.0',
    'foxglove-sdk>=0.30.3,<0.31',     # the live view's WebSocket server (viz/foxglove_live.py)
    'capytaine>=3.0,<4',               # BEM (analysis/bem, the hydro command)
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'benchmarks']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/msg_config', sorted(glob('msg_config/*.yaml'))),
        ('share/' + PACKAGE + '/bags', sorted(glob('bags/*.mcap') + glob('bags/*_truth.csv'))),
        ('share/' + PACKAGE + '/msg_config/hydro', sorted(glob('msg_config/hydro/*.npz'))),
    ],
    install_requires=INSTALL_REQUIRES,
    extras_require={'test': ['pytest']},
    zip_safe=False,
    maintainer='floating_bridge_twin maintainers',
    maintainer_email='maintainers@floating-bridge-twin.org',
    description='Real-time digital twin of a floating ribbon-pontoon bridge.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'floating-bridge-twin = floating_bridge_twin.cli.main:main',
            'twin = floating_bridge_twin.ros.launch:twin_main',
            'play = floating_bridge_twin.ros.launch:play_main',
            'replay = floating_bridge_twin.cli.cmd_replay:replay_main',
            'plot = floating_bridge_twin.cli.cmd_replay:plot_main',
        ],
    },
)
