"""ament_python build of quad_ftc (colcon, pip)."""

from glob import glob
import os
import runpy

from setuptools import find_packages, setup

PACKAGE = 'quad_ftc'
HERE = os.path.dirname(os.path.abspath(__file__))
# One list of executables for setup.py, the launcher and the launch file.
executables = runpy.run_path(os.path.join(HERE, PACKAGE, 'node_list.py'))
version = runpy.run_path(os.path.join(HERE, PACKAGE, '__init__.py'))['__version__']
scripts = dict(executables['CONSOLE_SCRIPTS'], **executables['NODES'], **executables['TOOLS'])

setup(
    name=PACKAGE,
    version=version,
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + PACKAGE + '/config/cases', glob('config/cases/*.yaml')),
        ('share/' + PACKAGE + '/config/worlds', glob('config/worlds/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
    ],
    python_requires='>=3.11',
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='quad_ftc developers',
    maintainer_email='quad-ftc@example.org',
    description='Fault-tolerant quadrotor control on ROS 2 (NASMC / MASMC, Nguyen & Hong '
                '2019).',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in scripts.items()],
    },
)
