from glob import glob

from setuptools import find_packages, setup

package_name = "ehs_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ehs_adrc maintainers",
    maintainer_email="maintainers@ehs-adrc.org",
    description="Bringup of ehs_adrc: the launch files and the composed real-time process (rt_loop).",
    license="Apache-2.0",
    entry_points={"console_scripts": ["rt_loop = ehs_bringup.rt_loop:main"]},
)
