from glob import glob

from setuptools import find_packages, setup

package_name = 'dexgrasp_dataset'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
        ('share/' + package_name + '/data', glob('data/*.json')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='DexGrasp developers',
    maintainer_email='dev@dexgrasp.invalid',
    description='DFC-style grasp synthesis for the five MultiDex hands and the grasp dataset loader.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'synthesize_grasps = dexgrasp_dataset.cli:main',
            'dataset_report = dexgrasp_dataset.report:main',
            'revalidate_dataset = dexgrasp_dataset.revalidate:main',
            'migrate_dataset = dexgrasp_dataset.migrate:main',
            'benchmark_synthesis = dexgrasp_dataset.benchmark:main',
        ],
    },
)
