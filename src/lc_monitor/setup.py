from glob import glob

from setuptools import find_packages, setup

package_name = "lc_monitor"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", sorted(glob("config/*.yaml"))),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="lcsim maintainers",
    maintainer_email="maintainers@example.org",
    description="Limit-cycle prediction, online detection, recording and analysis (lcsim).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "monitor = lc_monitor.monitor.node:main",
            "recorder = lc_monitor.recording.node:main",
            "lcsim = lc_monitor.app.cli:main",
        ],
    },
)
