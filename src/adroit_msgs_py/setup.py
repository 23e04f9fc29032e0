from setuptools import find_packages, setup

PACKAGE = "adroit_msgs_py"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["*.xml"]},  # the Fast DDS profile of adroit_msgs_py.dds
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ADROIT ROS maintainers",
    maintainer_email="maintainers@adroit-ros.org",
    description="The ADROIT interface contract: topic, service and parameter names, QoS profiles, state/action layouts and numpy codecs over standard ROS 2 messages.",
    license="Apache-2.0",
)
