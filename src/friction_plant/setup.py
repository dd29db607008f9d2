from setuptools import find_packages, setup

package_name = "friction_plant"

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
    description="Mass with friction models, integrated as a ROS 2 plant node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "plant = friction_plant.node:main",
        ],
    },
)
