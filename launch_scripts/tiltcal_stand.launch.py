"""ROS 2 launch file: the stack for a real stand, as launch_scripts/stand_stack.sh.

    ros2 launch launch_scripts/tiltcal_stand.launch.py imu:=/stand/imu \
        calibration:=/path/cal.yaml [reference:=/stand/reference] [bin_dir:=target/release]

No simulator: tiltcal_tumble and tiltcal_correct on the stand's topics, with
the parameter files in params/.
"""
import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.substitutions import LaunchConfiguration

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def node(name, *extra):
    return ExecuteProcess(
        cmd=[[LaunchConfiguration("bin_dir"), "/", name], "--ros-args",
             "--params-file", os.path.join(ROOT, "params", name + ".yaml"),
             "-r", ["imu/data_raw:=", LaunchConfiguration("imu")],
             "-r", ["turntable/reference:=", LaunchConfiguration("reference")], *extra],
        name=name, output="screen")


def generate_launch_description():
    cal = LaunchConfiguration("calibration")
    return LaunchDescription([
        DeclareLaunchArgument("imu", description="the stand's sensor_msgs/Imu topic"),
        DeclareLaunchArgument("calibration", description="calibration file to start with and to refit"),
        DeclareLaunchArgument("reference", default_value="turntable/reference"),
        DeclareLaunchArgument("journal", default_value=os.path.join(ROOT, "out", "stand_stack", "sessions")),
        DeclareLaunchArgument("bin_dir", default_value=os.path.join(ROOT, "target", "release")),
        node("tiltcal_tumble", "-p", ["journal_dir:=", LaunchConfiguration("journal")],
             "-p", ["calibration_file:=", cal]),
        node("tiltcal_correct", "-p", ["calibration_file:=", cal]),
    ])
