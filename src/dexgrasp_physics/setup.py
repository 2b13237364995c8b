from setuptools import find_packages, setup

package_name = 'dexgrasp_physics'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='DexGrasp developers',
    maintainer_email='dev@dexgrasp.invalid',
    description='Physics Discriminator in MuJoCo: refinement, acceleration test, penetration depth.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'physics_node = dexgrasp_physics.physics_node:main',
            'validate_grasps = dexgrasp_physics.cli:main',
            'benchmark_physics = dexgrasp_physics.benchmark:main',
            'crosscheck_physics = dexgrasp_physics.crosscheck:main',
            'crosscheck_reconstruction = dexgrasp_physics.crosscheck_reconstruction:main',
            'reconstruction_chamfer = dexgrasp_physics.reconstruction_report:main',
        ],
    },
)
