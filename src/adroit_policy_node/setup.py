from setuptools import find_packages, setup

PACKAGE = "adroit_policy_node"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        # pip ignores setup.cfg's install_scripts; ship the executables here so
        # that `ros2 run` finds them in lib/<pkg> in a venv too.
        (f"lib/{PACKAGE}", ["scripts/policy", "scripts/teleop"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ADROIT ROS maintainers",
    maintainer_email="maintainers@adroit-ros.org",
    description="The 20 Hz ADROIT controller: time-varying linear-Gaussian, neural-network and nearest-neighbor policies, and the glove teleoperation mapping.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "policy = adroit_policy_node.policy_node:main",
            "teleop = adroit_policy_node.teleop_node:main",
        ],
    },
)
