"""Independent readers and a writer of rosbag2 / MCAP bags, for tiltcal's tests.

    bags.py dump BAG_DIR          every message, decoded by Foxglove's mcap_ros2
                                  and by rosbags (through metadata.yaml), as JSON lines
    bags.py write FIT_CSV OUT     a stand bag OUT.mcap written by mcap_ros2 from a fit
                                  CSV, and OUT.csv: the rows tiltcal must take from it

Floats are printed as the hex of their IEEE 754 bits, so nothing is lost.
"""

import csv
import dataclasses
import json
import math
import os
import struct
import sys

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SEP = "=" * 80

TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
# As ROS 2 Jazzy's common_interfaces define them.
IMU = (
    "std_msgs/Header header\n"
    "geometry_msgs/Quaternion orientation\n"
    "float64[9] orientation_covariance\n"
    "geometry_msgs/Vector3 angular_velocity\n"
    "float64[9] angular_velocity_covariance\n"
    "geometry_msgs/Vector3 linear_acceleration\n"
    "float64[9] linear_acceleration_covariance\n"
    f"{SEP}\nMSG: std_msgs/Header\n{HEADER}"
    f"{SEP}\nMSG: builtin_interfaces/Time\n{TIME}"
    f"{SEP}\nMSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    f"{SEP}\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
)


def ours(name):
    with open(os.path.join(REPO, "msg", "msg", name + ".msg")) as f:
        text = f.read()
    return text + f"{SEP}\nMSG: std_msgs/Header\n{HEADER}{SEP}\nMSG: builtin_interfaces/Time\n{TIME}"


def plain(value):
    """A decoded message as JSON-able data, floats as bit patterns."""
    if isinstance(value, bool):
        return value
    if isinstance(value, float):
        return "f:" + struct.pack("<d", value).hex()
    if isinstance(value, int) or isinstance(value, str):
        return value
    if hasattr(value, "tolist"):  # numpy arrays (rosbags)
        return [plain(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if dataclasses.is_dataclass(value):
        names = [f.name for f in dataclasses.fields(value)]
    elif hasattr(value, "__slots__"):
        names = list(value.__slots__)
    else:
        names = list(vars(value))
    return {n: plain(getattr(value, n)) for n in names if not n.startswith("_")}


def dump(bag_dir):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    files = sorted(f for f in os.listdir(bag_dir) if f.endswith(".mcap"))
    for name in files:
        for m in read_ros2_messages(os.path.join(bag_dir, name), log_time_order=False):
            print(json.dumps({
                "reader": "mcap_ros2",
                "topic": m.channel.topic,
                "log_time": m.log_time_ns,
                "msg": plain(m.ros_msg),
            }))
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag_dir) as reader:
        for connection in reader.connections:
            if connection.msgtype.startswith("tiltcal_msgs/"):
                store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        for connection, timestamp, raw in reader.messages():
            msg = store.deserialize_cdr(raw, connection.msgtype)
            print(json.dumps({
                "reader": "rosbags",
                "topic": connection.topic,
                "log_time": timestamp,
                "msg": plain(msg),
            }))


def write(fit_csv, out):
    from mcap_ros2.writer import Writer

    start, period, move = 1_767_225_600_000_000_000, 10_000_000, 200_000_000
    with open(fit_csv) as f:
        # A leading `# stand_accuracy_deg:` line is tiltcal's comment, not a row.
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    with open(out + ".mcap", "wb") as f, open(out + ".csv", "w", newline="") as c:
        equivalent = csv.writer(c)
        equivalent.writerow(["ax", "ay", "az", "inclination_deg", "toolface_deg"])
        writer = Writer(f)
        imu_schema = writer.register_msgdef("sensor_msgs/msg/Imu", IMU)
        ref_schema = writer.register_msgdef("tiltcal_msgs/msg/StandReference", ours("StandReference"))
        t, last = start, None
        for row in rows:
            reference = (float(row["inclination_deg"]), float(row["toolface_deg"]))
            incl, tf = math.radians(reference[0]), math.radians(reference[1])
            if reference != last:
                for settled in (False, True):
                    header = {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "stand"}
                    writer.write_message("/turntable/reference", ref_schema, {
                        "header": header, "inclination": incl, "toolface": tf, "settled": settled,
                    }, log_time=t, publish_time=t)
                    t += move
                last = reference
            a = [float(row[k]) for k in ("ax", "ay", "az")]
            header = {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "imu"}
            writer.write_message("/imu/data_raw", imu_schema, {
                "header": header,
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                "orientation_covariance": [0.0] * 9,
                "angular_velocity": {"x": 0.0, "y": 0.0, "z": 0.0},
                "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": {"x": a[0], "y": a[1], "z": a[2]},
                "linear_acceleration_covariance": [0.0] * 9,
            }, log_time=t, publish_time=t)
            # The row tiltcal must make of it: the reference back in degrees.
            equivalent.writerow([repr(v) for v in a + [math.degrees(incl), math.degrees(tf)]])
            t += period
        writer.finish()


if __name__ == "__main__":
    if sys.argv[1] == "dump":
        dump(sys.argv[2])
    elif sys.argv[1] == "write":
        write(sys.argv[2], sys.argv[3])
    else:
        sys.exit("usage: bags.py dump BAG_DIR | write FIT_CSV OUT")
