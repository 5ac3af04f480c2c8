"""Packaging of the auv_reconfig ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'auv_reconfig'

# One 'name = module:function' per executable; the nodes join this list.
console_scripts = [
    'auv-reconfig = auv_reconfig.app.cli:main',
    'simulator = auv_reconfig.nodes.simulator:console',
    'controller = auv_reconfig.nodes.controller:console',
    'allocator = auv_reconfig.nodes.allocator:console',
    'supervisor = auv_reconfig.nodes.supervisor:console',
    'loop = auv_reconfig.nodes.loop:console',
    'optimizer = auv_reconfig.nodes.optimizer:console',
    'recorder = auv_reconfig.nodes.recorder:console',
    'replay = auv_reconfig.nodes.replay:console',
    'live = auv_reconfig.nodes.live:console',
]


def share(subdir, pattern):
    """Return a data_files entry installing repo files under share/<package>/<subdir>."""
    return (f'share/{package_name}/{subdir}', sorted(glob(pattern)))


setup(
    name=package_name,
    version='0.1.0',
    # The include list keeps .venv, build/, install/ and test/ out even if one of
    # them ever holds an __init__.py.
    packages=find_packages(
        include=[package_name, f'{package_name}.*'],
        exclude=['test', 'test.*'],
    ),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{package_name}']),
        (f'share/{package_name}', ['package.xml']),
        share('config', 'config/*.yaml'),
        share('config', 'config/*.xml'),
        share('config/vehicles', 'config/vehicles/*.yaml'),
        share('config/missions', 'config/missions/*.yaml'),
        share('config/plans', 'config/plans/*.yaml'),  # the missions' plan.file: ../plans/
        share('config/foxglove', 'config/foxglove/*.json'),
        share('config/studies', 'config/studies/*.yaml'),
        share('launch', 'launch/*.py'),
        # On PATH after sourcing the install (the console scripts live in lib/<pkg>,
        # where ros2 run looks, and are not).
        ('bin', ['scripts/auv-reconfig']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='auv_reconfig maintainers',
    maintainer_email='maintainer@auv-reconfig.org',
    description='Propulsion reconfiguration of an AUV with vectored thrusters by genetic '
    'optimization.',
    license='Apache-2.0',
    entry_points={'console_scripts': console_scripts},
)
