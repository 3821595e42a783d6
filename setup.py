"""Build the orientation_estimator ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'orientation_estimator'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'bench']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'rosbags'],
    zip_safe=True,
    maintainer='orientation_estimator maintainers',
    maintainer_email='maintainers@orientation-estimator.invalid',
    description='Quaternion EKF orientation estimator for IMUs, with bag replay and a ROS 2 node',
    license='Apache-2.0',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'calibrate = orientation_estimator.tools.calibrate:main',
            'orientation_estimator_node = orientation_estimator.ros.node:main',
            'replay = orientation_estimator.tools.replay:main',
            'simulate = orientation_estimator.tools.simulate:main',
            'tune = orientation_estimator.tools.tune:main',
        ],
    },
)
