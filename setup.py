"""
ament_python package mecanum_base.

Installed two ways, both giving the ROS layout that `ros2 run` expects:
- `colcon build` (setup.py install/develop): setup.cfg puts the console scripts in
  <prefix>/lib/mecanum_base/.
- `pip install .` (a wheel): a wheel ignores setup.cfg's install_scripts and puts the console
  scripts in <prefix>/bin/, so install_data adds a small launcher for each of them in
  <prefix>/lib/mecanum_base/ that execs its twin in <prefix>/bin/.
"""

import glob
import os
import stat

# setuptools first: it provides distutils (and so install_data) where Python has dropped it.
from setuptools import find_packages, setup  # noqa: I100

from distutils.command.install_data import install_data  # noqa: I100, I202

package_name = 'mecanum_base'
executables = {
    'mecanum_driver': 'mecanum_base.nodes.driver:main',
    'mecanum_sim': 'mecanum_base.nodes.sim:main',
    'mecanum_demo': 'mecanum_base.tools.demo:main',
    'mecanum_calibrate': 'mecanum_base.nodes.calibrate:main',
    'mecanum_follow': 'mecanum_base.nodes.follow:main',
}

LAUNCHER = (
    '#!/bin/sh\n'
    '# Installed by the mecanum_base wheel so that `ros2 run mecanum_base {name}` finds it.\n'
    'exec "$(dirname "$0")/../../bin/{name}" "$@"\n'
)


class InstallData(install_data):
    """Install data files, plus lib/<package>/ launchers when the scripts go elsewhere."""

    def run(self):
        super().run()
        scripts_dir = os.path.normpath(self.get_finalized_command('install').install_scripts)
        if scripts_dir.endswith(os.path.join('lib', package_name)):
            return  # colcon: the console scripts are already in lib/<package>/
        lib_dir = os.path.join(self.install_dir, 'lib', package_name)
        self.mkpath(lib_dir)
        for name in executables:
            path = os.path.join(lib_dir, name)
            with open(path, 'w') as f:
                f.write(LAUNCHER.format(name=name))
            os.chmod(path, os.stat(path).st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
            self.outfiles.append(path)


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/mecanum_base.yaml']),
        ('share/' + package_name + '/launch',
         sorted(glob.glob('launch/*.launch.xml') + glob.glob('launch/*.launch.py'))),
    ],
    # mcap, mcap-ros2-support: --record and mecanum_calibrate --bag (mecanum_base/bag.py)
    install_requires=['setuptools', 'numpy', 'pyyaml', 'mcap', 'mcap-ros2-support'],
    extras_require={'plot': ['matplotlib']},
    zip_safe=True,
    maintainer='mecanum_base maintainers',
    maintainer_email='maintainers@mecanum-base.invalid',
    description='Driver and simulated base for a four-Mecanum-wheel omnidirectional robot.',
    license='Apache-2.0',
    tests_require=['pytest'],
    cmdclass={'install_data': InstallData},
    entry_points={
        'console_scripts': ['%s = %s' % item for item in executables.items()],
    },
)
