from glob import glob

from setuptools import find_packages, setup

package_name = 'dexgrasp_affordance'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['tasks.toml']},   # the task vocabulary is data beside tasks.py
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
        # The shipped checkpoint travels with the install so `ros2 run` finds it without the source tree.
        ('share/' + package_name + '/checkpoints', glob('checkpoints/*.pt')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='DexGrasp developers',
    maintainer_email='dev@dexgrasp.invalid',
    description='Open-vocabulary affordance segmentation (OpenAD-style) and its ROS 2 node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'affordance_node = dexgrasp_affordance.affordance_node:main',
            'segment_affordance = dexgrasp_affordance.cli:main',
            'train_affordance = dexgrasp_affordance.train:main',
            'evaluate_affordance = dexgrasp_affordance.evaluate:main',
            'make_grasp_objects = dexgrasp_affordance.data.grasp_objects:main',
        ],
    },
)
