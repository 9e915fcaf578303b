from setuptools import find_packages, setup

package_name = "ehs_record"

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
    description="Recording of ehs runs: the recorder node (every topic into rosbag2 bags, MCAP or sqlite3) and "
                "bag I/O (reading runs back as columns).",
    license="Apache-2.0",
    entry_points={"console_scripts": ["recorder = ehs_record.recorder_node:main",
                                      "bag_check = ehs_record.bagcheck:main",
                                      "bag_retime = ehs_record.retime:main",
                                      "bag_repair = ehs_record.repair:main",
                                      "telemetry_tap = ehs_record.tap:main"]},
)
