import os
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
        # every configuration folder (plants, scenarios, experiments, CAN, ...), found by ehs_core.files
        *[("share/" + package_name + "/config/" + os.path.basename(d), sorted(glob(d + "/*.*")))
          for d in sorted(glob("../../config/*")) if os.path.isdir(d)],
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ehs_adrc maintainers",
    maintainer_email="maintainers@ehs-adrc.org",
    description="The ROS-free kernel of ehs_adrc: plug-in interfaces and registries, plant models, signals, "
                "parameter sets, integrators, trajectories, disturbances, sensors, metrics and the configuration schema.",
    license="Apache-2.0",
    entry_points={
        # the kernel's own plug-ins: the two plant models and the null observer
        "ehs.plants": [
            "valve = ehs_core.models.valve:ValveModel",
            "eha = ehs_core.models.eha:EHAModel",
        ],
        "ehs.observers": ["none = ehs_core.interfaces:NullObserver"],
    },
)
