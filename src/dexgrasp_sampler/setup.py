from glob import glob

from setuptools import find_packages, setup

package_name = 'dexgrasp_sampler'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
        ('share/' + package_name + '/checkpoints', glob('checkpoints/*.pt') + glob('checkpoints/*.json')
         + glob('checkpoints/*.png') + glob('checkpoints/*.csv')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='DexGrasp developers',
    maintainer_email='dev@dexgrasp.invalid',
    description='MultiHandDiffuser grasp sampler: model, training, CLI, benchmark and ROS 2 node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sampler_node = dexgrasp_sampler.sampler_node:main',
            'sample_grasps = dexgrasp_sampler.cli:main',
            'benchmark_sampler = dexgrasp_sampler.benchmark:main',
            'train_sampler = dexgrasp_sampler.workspace:main',
            'evaluate_sampler = dexgrasp_sampler.evaluation:main',
            'evaluation_table = dexgrasp_sampler.tables:main',
            'harvest_grasps = dexgrasp_sampler.harvest:main',
        ],
    },
)
