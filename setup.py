"""ament_python / pip packaging of floating_bridge_twin."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'floating_bridge_twin'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'benchmarks']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/msg_config', glob('msg_config/*.yaml')),
        ('share/' + PACKAGE + '/bags', glob('bags/*.mcap')),
    ],
    package_data={PACKAGE: ['data/*.yaml']},
    include_package_data=True,
    install_requires=['setuptools', 'numpy', 'scipy', 'PyYAML'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='floating_bridge_twin maintainers',
    maintainer_email='maintainers@floating-bridge-twin.org',
    description='Real-time digital twin of a floating ribbon-pontoon bridge.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'floating-bridge-twin = floating_bridge_twin.cli.main:main',
            'twin = floating_bridge_twin.ros.node:main',
            'play = floating_bridge_twin.ros.player:main',
            'replay = floating_bridge_twin.cli.cmd_replay:replay_main',
            'plot = floating_bridge_twin.cli.cmd_replay:plot_main',
        ],
    },
)
