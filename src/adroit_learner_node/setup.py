from setuptools import find_packages, setup

PACKAGE = "adroit_learner_node"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    # per-task learner configurations (tasks.task_config); the operator's strategy library (demo.library);
    # the default generalization study (generalize.settings)
    package_data={PACKAGE: ["tasks/config/*.yaml", "demo/data/*.yaml", "generalize/data/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", ["launch/learn.launch.xml", "launch/demo.launch.xml"]),
        # pip ignores setup.cfg's install_scripts; ship the executables here so
        # that `ros2 run` finds them in lib/<pkg> in a venv too.
        (f"lib/{PACKAGE}", ["scripts/learner", "scripts/operator", "scripts/adroit"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ADROIT ROS maintainers",
    maintainer_email="maintainers@adroit-ros.org",
    description="The ADROIT learner: local linear models with a GMM prior and KL-constrained LQG (guided-policy-search style), learning from experience and imitation.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "learner = adroit_learner_node.learner_node:main",
            "operator = adroit_learner_node.demo.operator_node:main",
            "adroit = adroit_learner_node.cli:main",
        ],
    },
)
