from setuptools import find_packages, setup

package_name = "lc_pid"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lcsim maintainers",
    maintainer_email="maintainers@example.org",
    description="PID position controller with control_toolbox semantics as a ROS 2 node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "pid = lc_pid.node:main",
        ],
    },
)
