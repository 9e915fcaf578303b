from glob import glob

from setuptools import find_packages, setup

package_name = "ehs_plant_sim"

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
    description="Simulated plant node: valve-controlled EHSS or pump-controlled EHA, lockstep or real time.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["plant_node = ehs_plant_sim.plant_node:main"]},
)
