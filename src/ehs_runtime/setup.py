from setuptools import find_packages, setup

package_name = "ehs_runtime"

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
    maintainer="ehs_adrc maintainers",
    maintainer_email="maintainers@ehs-adrc.org",
    description="The ROS-free loop of ehs_adrc: plant simulator, control stack, offline runners, scenario files, "
                "offline batch and the real-time loop core.",
    license="Apache-2.0",
    entry_points={},
)
