from glob import glob

from setuptools import find_packages, setup

package_name = 'dexgrasp_selector'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/examples', glob('examples/*.npz')),
        ('share/' + package_name + '/examples/inputs_bag', glob('examples/inputs_bag/*')),
        ('share/' + package_name + '/config', glob('config/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='DexGrasp developers',
    maintainer_email='dev@dexgrasp.invalid',
    description='Functional grasp selection and the PlanFunctionalGrasp service and action.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'selector_node = dexgrasp_selector.selector_node:main',
            'run_graph = dexgrasp_selector.graph:main',
            'dexgrasp_bag = dexgrasp_selector.bags:main',
            'plan_client = dexgrasp_selector.example_client:main',
            'benchmark_graph = dexgrasp_selector.graph_benchmark:main',
            'benchmark_reliability = dexgrasp_selector.reliability:main',
            'evaluate_functional = dexgrasp_selector.functional_cli:main',
            'select_functional_grasps = dexgrasp_selector.functional_harvest:main',
        ],
    },
)
