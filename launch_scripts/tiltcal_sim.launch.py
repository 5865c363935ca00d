"""ROS 2 launch file: the stack on the simulated stand, as launch_scripts/sim_stack.sh.

    ros2 launch launch_scripts/tiltcal_sim.launch.py [bin_dir:=target/release] [work_dir:=out/sim_stack]

The nodes are plain executables (built by cargo), started with the parameter
files in params/. The work directory is made at launch and the corrector
starts with params/example_calibration.yaml copied there (unless one is
there already); a refit replaces that copy. Set ROS_DOMAIN_ID as usual; the
nodes stay on 127.0.0.1 unless ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET.
"""
import os
import shutil

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.substitutions import LaunchConfiguration

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def nodes(context):
    bin_dir = LaunchConfiguration("bin_dir").perform(context)
    work = LaunchConfiguration("work_dir").perform(context)
    os.makedirs(work, exist_ok=True)
    calibration = os.path.join(work, "calibration.yaml")
    if not os.path.exists(calibration):
        shutil.copy(os.path.join(ROOT, "params", "example_calibration.yaml"), calibration)

    def node(name, *extra):
        return ExecuteProcess(
            cmd=[os.path.join(bin_dir, name), "--ros-args",
                 "--params-file", os.path.join(ROOT, "params", name + ".yaml"), *extra],
            name=name, output="screen")

    return [
        node("tiltcal_sim", "-p", "truth_file:=" + os.path.join(work, "truth.yaml")),
        node("tiltcal_tumble", "-p", "journal_dir:=" + os.path.join(work, "sessions"),
             "-p", "calibration_file:=" + calibration),
        node("tiltcal_correct", "-p", "calibration_file:=" + calibration),
    ]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("bin_dir", default_value=os.path.join(ROOT, "target", "release")),
        DeclareLaunchArgument("work_dir", default_value=os.path.join(ROOT, "out", "sim_stack")),
        OpaqueFunction(function=nodes),
    ])
