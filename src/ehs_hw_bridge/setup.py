from setuptools import find_packages, setup

package_name = "ehs_hw_bridge"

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
    description="Hardware bridge of the pump bench (MD03, encoder, pressure transmitters over CAN).",
    license="Apache-2.0",
    entry_points={"console_scripts": ["bridge_node = ehs_hw_bridge.bridge_node:main",
                                      "bench_emulator = ehs_hw_bridge.emulator:main",
                                      "commission = ehs_hw_bridge.commission:main"],
                  # python-can finds interfaces by this group: can.Bus(interface="loopcan")
                  "can.interface": ["loopcan = ehs_hw_bridge.loopcan:LoopCanBus"]},
)
