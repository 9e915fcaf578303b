from glob import glob

from setuptools import find_packages, setup

package_name = "ehs_core"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config/plants", glob("../../config/plants/*.yaml")),
        ("share/" + package_name + "/config/scenarios", glob("../../config/scenarios/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ehs_adrc maintainers",
    maintainer_email="maintainers@ehs-adrc.org",
    description="ROS-free kernel of ehs_adrc: models, parameter sets, integrators, trajectories, disturbances, metrics, registries and the sampled closed loop.",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
