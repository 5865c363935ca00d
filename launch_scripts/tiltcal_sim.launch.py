"""ROS 2 launch file: the stack on the simulated stand, as launch_scripts/sim_stack.sh.

    ros2 launch launch_scripts/tiltcal_sim.launch.py [bin_dir:=target/release] [work_dir:=out/sim_stack]

The nodes are plain executables (built by cargo), started with the parameter
files in params/. Set ROS_DOMAIN_ID as usual; they stay on 127.0.0.1 unless
ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET.
"""
import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.substitutions import LaunchConfiguration

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def node(name, *extra):
    return ExecuteProcess(
        cmd=[[LaunchConfiguration("bin_dir"), "/", name], "--ros-args",
             "--params-file", os.path.join(ROOT, "params", name + ".yaml"), *extra],
        name=name, output="screen")


def generate_launch_description():
    work = LaunchConfiguration("work_dir")
    return LaunchDescription([
        DeclareLaunchArgument("bin_dir", default_value=os.path.join(ROOT, "target", "release")),
        DeclareLaunchArgument("work_dir", default_value=os.path.join(ROOT, "out", "sim_stack")),
        node("tiltcal_sim", "-p", ["truth_file:=", work, "/truth.yaml"]),
        node("tiltcal_tumble", "-p", ["journal_dir:=", work, "/sessions"],
             "-p", ["calibration_file:=", work, "/calibration.yaml"]),
        node("tiltcal_correct", "-p", ["calibration_file:=", work, "/calibration.yaml"]),
    ])
