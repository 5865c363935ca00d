//! The interfaces of `io::messages`, as ROS 2 messages of ros2-client.

pub use crate::io::messages::*;
use ros2_client::Message;

macro_rules! messages {
    ($($name:ident),* $(,)?) => { $(impl Message for $name {})* };
}

messages!(
    Time,
    Header,
    Quaternion,
    Vector3,
    Imu,
    Attitude,
    StandReference,
    TriggerRequest,
    TriggerResponse,
    KeyValue,
    DiagnosticStatus,
    DiagnosticArray,
    RecordStationRequest,
    RecordStationResponse,
    MoveToRequest,
    MoveToResponse,
);
