from catkin_pkg.python_setup import generate_distutils_setup
from setuptools import setup

setup(**generate_distutils_setup(packages=["ssma_learning", "ssma_learning.ros", "ssma_learning.ros.nodes", "ssma_learning.offline"], package_dir={"": "src"}))
