"""Setup for the resonant_ctrl ament_python package."""

from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'resonant_ctrl'

NODES = ['trajectory', 'ik', 'controller', 'motor_sim', 'mcap_logger', 'container', 'live_view']

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    # PEP 561: the package is typed (mypy checks it in test/test_types.py).
    package_data={PACKAGE: ['py.typed', 'bag/share/*/msg/*.msg']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        (os.path.join('share', PACKAGE, 'launch'), glob('launch/*.launch.py')),
        (os.path.join('share', PACKAGE, 'config'), glob('config/*.yaml')),
    ],
    # rclpy and the message packages are deliberately absent: on a ROS 2 workstation they come
    # from the distribution; on a plain machine from requirements-ros-pypi.txt.
    install_requires=[
        'setuptools',
        'numpy>=1.24',
        'scipy>=1.10',
        'control>=0.10',
        'mpmath>=1.4,<2',
        'mcap>=1.1',
        'zstandard',
        'lz4',
        'PyYAML',
        'matplotlib',
        # The rigid-arm simulator (motor_sim dynamics: mujoco).
        'mujoco==4.1.0',
        # The live view (live_view node, run --live): a Foxglove WebSocket server.
        'foxglove-sdk==0.30.3',
    ],
    # `resonant-ctrl tune --scheduler ADDRESS` submits to a Dask cluster: optional, since the
    # local parallel sweep (the default) needs only the standard library. Install it with
    # `pip install 'resonant_ctrl[distributed]'` (requirements-dev.txt pins it for the tests).
    extras_require={
        'distributed': ['dask[distributed]>=2024.1'],
    },
    zip_safe=True,
    maintainer='resonant_ctrl developers',
    maintainer_email='resonant-ctrl@example.org',
    description='Discrete resonant controllers at 1 kHz for a 3-joint arm tracing an ellipse.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            f'{node} = {PACKAGE}.nodes.{node}:main' for node in NODES
        ] + [
            f'resonant-ctrl = {PACKAGE}.cli.main:main',
        ],
    },
)
