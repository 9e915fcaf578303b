from glob import glob

from setuptools import find_packages, setup

package_name = "ehs_controllers"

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
    description="Controllers of the thesis (backstepping, DESMO-BC, NN-DOB SMC, DSC, PID, PIDVFF, STW) and the controller node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["controller_node = ehs_controllers.controller_node:main"],
        # the controllers as plug-ins of the kernel's registry (ehs_core.registry)
        "ehs.controllers": [
            "pid = ehs_controllers.pid:PID",
            "pidvff = ehs_controllers.pid:PIDVFF",
            "backstepping = ehs_controllers.backstepping:Backstepping",
            "openloop = ehs_controllers.openloop:OpenLoop",
            "nn_smc = ehs_controllers.nnsmc:NNSMC",
            "dsc = ehs_controllers.dsc:DSC",
            "stw = ehs_controllers.stw:SuperTwisting",
        ],
    },
)
