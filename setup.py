"""pip install of the ROS-free hmmapf_ros library (the ROS package itself builds with colcon).

Version, executables and package data come from the same files colcon uses: package.xml,
resource/executables.txt and the hmmapf_ros/data/ and config/ folders.
"""

from pathlib import Path
import xml.etree.ElementTree as ElementTree

from setuptools import Extension, find_packages, setup

HERE = Path(__file__).resolve().parent
PACKAGE = 'hmmapf_ros'


def read_version():
    """Return the <version> of package.xml."""
    return ElementTree.parse(HERE / 'package.xml').getroot().findtext('version')


def read_executables():
    """Return console_scripts lines from resource/executables.txt ("name module:function")."""
    scripts = []
    for line in (HERE / 'resource' / 'executables.txt').read_text().splitlines():
        line = line.strip()
        if line and not line.startswith('#'):
            name, entry = line.split()
            scripts.append(f'{name} = {entry}')
    return scripts


setup(
    name=PACKAGE,
    version=read_version(),
    description='Activity-guided annealed particle filtering for 3D tracking of a walking person',
    license='Apache-2.0',
    python_requires='>=3.10',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*']),
    package_data={PACKAGE: ['data/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml', 'resource/executables.txt']),
        (f'share/{PACKAGE}/config', sorted(str(p.relative_to(HERE))
                                           for p in (HERE / 'config').glob('*') if p.is_file())),
    ],
    install_requires=['numpy', 'scipy', 'opencv-python-headless', 'pyyaml'],
    extras_require={
        'bags': ['rosbags', 'mcap', 'mcap-ros2-support'],
        'plots': ['matplotlib'],
        'test': ['pytest', 'hmmlearn'],
    },
    entry_points={'console_scripts': read_executables()},
    # The C weighting function, background model and filter layers, loaded with ctypes by
    # hmmapf_ros/native.py (not a CPython extension: it needs no Python headers, and the library
    # falls back to numpy and OpenCV without it).
    ext_modules=[Extension(f'{PACKAGE}._hmmapf_native',
                           ['src/hmmapf_native.c', 'src/hmmapf_background.c',
                            'src/hmmapf_filter.c'],
                           libraries=['m'],
                           extra_compile_args=['-O3', '-fno-math-errno', '-fno-fast-math',
                                               '-std=c99'])],
)
