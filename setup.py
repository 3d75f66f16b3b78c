"""ament_python package dpf_control: holds the Python packages dpf_control and dpf_sim."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'dpf_control'

EXECUTABLES = {
    'dpf_simulator': 'dpf_control.ros.simulator_node:main',
    'dpf_controller': 'dpf_control.ros.controller_node:main',
    'dpf_path': 'dpf_control.tools.path:main',
    'dpf_speed': 'dpf_control.tools.speed:main',
    'dpf_record': 'dpf_control.tools.record:main',
    'dpf_replay': 'dpf_control.tools.replay:main',
    'dpf_bag': 'dpf_control.tools.bag:main',
    'dpf_eval': 'dpf_control.tools.evaluate:main',
    'dpf_run': 'dpf_control.tools.run:main',
    'dpf_sweep': 'dpf_control.tools.sweep:main',
    'dpf_compare': 'dpf_control.tools.compare:main',
}

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/config/scenarios', glob('config/scenarios/*.yaml')),
        (f'share/{PACKAGE}/config/benchmark', glob('config/benchmark/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='dpf_control maintainers',
    maintainer_email='maintainers@dpf-control.invalid',
    description='Dynamic path following control of a wheeled mobile robot (Yun and Sarkar).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [f'{exe} = {target}' for exe, target in EXECUTABLES.items()],
    },
)
