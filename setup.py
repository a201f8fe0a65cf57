"""Python package setup for catkin (devel space path for src/industrial_motion)."""
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(packages=[
    "industrial_motion",
    "industrial_motion.model",
    "industrial_motion.model.kinematics",
    "industrial_motion.planning",
    "industrial_motion.timing",
    "industrial_motion.execution",
    "industrial_motion.hardware",
    "industrial_motion.ethercat",
    "industrial_motion.ethercat.virtual",
    "industrial_motion.viz",
    "industrial_motion.ros",
], package_dir={"": "src"}))
