"""Run one launch file through the real ``launch`` API (LaunchService), as ``ros2 launch`` does,
and print what every process exited with, as JSON on the last line:

    python launch_runner.py PACKAGE FILE [name:=value ...]

Used by test_launch_runs.py in a process of its own (launch_ros starts its own rclpy context).
"""
import json
import os
import sys

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.launch_description_sources import PythonLaunchDescriptionSource


def main(argv):
    pkg, name, *pairs = argv
    path = os.path.join(get_package_share_directory(pkg), "launch", name)
    args = dict(p.split(":=", 1) for p in pairs)
    exits = []

    def on_exit(event, _context):
        exits.append([event.action.name, event.returncode])

    ls = LaunchService()
    ls.include_launch_description(LaunchDescription([
        RegisterEventHandler(OnProcessExit(on_exit=on_exit)),
        IncludeLaunchDescription(PythonLaunchDescriptionSource(path), launch_arguments=args.items()),
    ]))
    rc = ls.run()
    print(json.dumps({"rc": rc, "exits": exits}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
