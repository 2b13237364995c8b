from glob import glob

from setuptools import find_packages, setup

package_name = 'dexgrasp_hands'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.xml')),
        ('share/' + package_name + '/objects/generated', glob('objects/generated/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='DexGrasp developers',
    maintainer_email='dev@dexgrasp.invalid',
    description='Hand models, kinematics and object loading shared by the DexGrasp nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'render_hands = dexgrasp_hands.cli:main',
        ],
    },
)
