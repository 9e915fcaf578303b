from glob import glob

from setuptools import find_packages, setup

package_name = "ehs_observers"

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
    description="State and disturbance observers of the thesis (Levant, DOB, ESO, UDE, ESMO, NN-DOB) and the observer node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["observer_node = ehs_observers.observer_node:main"],
        # the observers as plug-ins of the kernel's registry (ehs_core.registry)
        "ehs.observers": [
            "levant = ehs_observers.levant:Levant",
            "dob = ehs_observers.dob:DualDOB",
            "eso = ehs_observers.eso:SingleESO",
            "deso = ehs_observers.eso:DualESO",
            "ude = ehs_observers.ude:UDE",
            "desmo = ehs_observers.desmo:DualESMO",
            "esmo = ehs_observers.esmo:ESMO",
            "eso_dob = ehs_observers.eso_dob:EsoDob",
            "nndob = ehs_observers.nndob:NNDOB",
        ],
    },
)
