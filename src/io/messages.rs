//! Message and service types, field for field as their `.msg`/`.srv` files
//! (ours under `msg/`, the standard ones as ROS 2 Jazzy defines them). Field
//! order is the wire order (CDR, over DDS and in bags); `tests` holds the
//! structs to the files. Without ROS: bags use them too.

use serde::{Deserialize, Serialize};

macro_rules! message {
    ($(#[$doc:meta])* $name:ident { $($field:ident : $ty:ty),* $(,)? }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
        pub struct $name { $(pub $field: $ty),* }
    };
}

message!(
    /// builtin_interfaces/Time
    Time { sec: i32, nanosec: u32 }
);
message!(
    /// std_msgs/Header
    Header { stamp: Time, frame_id: String }
);
message!(
    /// geometry_msgs/Quaternion
    Quaternion { x: f64, y: f64, z: f64, w: f64 }
);
message!(
    /// geometry_msgs/Vector3
    Vector3 { x: f64, y: f64, z: f64 }
);
message!(
    /// sensor_msgs/Imu
    Imu {
        header: Header,
        orientation: Quaternion,
        orientation_covariance: [f64; 9],
        angular_velocity: Vector3,
        angular_velocity_covariance: [f64; 9],
        linear_acceleration: Vector3,
        linear_acceleration_covariance: [f64; 9],
    }
);
message!(
    /// tiltcal_msgs/Attitude
    Attitude {
        header: Header,
        inclination: f64,
        toolface: f64,
        gravity: f64,
        inclination_sigma: f64,
        toolface_sigma: f64,
        band: u8,
        quadrant: u8,
        stage: u8,
        status: u8,
        calibration_id: String,
    }
);
message!(
    /// tiltcal_msgs/StandReference
    StandReference { header: Header, inclination: f64, toolface: f64, settled: bool }
);
message!(
    /// std_srvs/Trigger request
    TriggerRequest { structure_needs_at_least_one_member: u8 }
);
message!(
    /// std_srvs/Trigger response
    TriggerResponse { success: bool, message: String }
);
message!(
    /// diagnostic_msgs/KeyValue
    KeyValue { key: String, value: String }
);
message!(
    /// diagnostic_msgs/DiagnosticStatus
    DiagnosticStatus { level: u8, name: String, message: String, hardware_id: String, values: Vec<KeyValue> }
);
message!(
    /// diagnostic_msgs/DiagnosticArray
    DiagnosticArray { header: Header, status: Vec<DiagnosticStatus> }
);
message!(
    /// tiltcal_msgs/RecordStation request
    RecordStationRequest { inclination: f64, toolface: f64, settle_time: f64, sample_count: u32, duration: f64 }
);
message!(
    /// tiltcal_msgs/RecordStation response
    RecordStationResponse {
        success: bool,
        message: String,
        station_id: u32,
        mean: [f64; 3],
        spread: [f64; 3],
        count: u32,
    }
);
message!(
    /// tiltcal_msgs/MoveTo request
    MoveToRequest { inclination: f64, toolface: f64 }
);
message!(
    /// tiltcal_msgs/MoveTo response
    MoveToResponse { success: bool, message: String, inclination: f64, toolface: f64 }
);

/// What the corrector publishes for one sample: `attitude`, and the input
/// with the corrected acceleration (`imu/data_corrected`; orientation
/// marked unknown). An empty `frame_id` keeps the input's.
pub fn corrected_messages(
    imu: Imu,
    out: &crate::core::live::LiveOutput,
    calibration_id: &str,
    frame_id: &str,
) -> (Attitude, Imu) {
    let mut header = imu.header.clone();
    if !frame_id.is_empty() {
        header.frame_id = frame_id.to_string();
    }
    let c = &out.corrected;
    let attitude = Attitude {
        header: header.clone(),
        inclination: c.attitude.inclination,
        toolface: c.attitude.toolface,
        gravity: out.gravity_mps2,
        inclination_sigma: out.inclination_sigma,
        toolface_sigma: out.toolface_sigma,
        band: c.band,
        quadrant: c.quadrant,
        stage: c.stage as u8,
        status: out.status as u8,
        calibration_id: calibration_id.to_string(),
    };
    let mut corrected = imu;
    corrected.header = header;
    corrected.linear_acceleration = Vector3 {
        x: out.accel_mps2[0],
        y: out.accel_mps2[1],
        z: out.accel_mps2[2],
    };
    corrected.orientation_covariance[0] = -1.0;
    (attitude, corrected)
}

/// ROS 2 (package, type) names of the interfaces above, for topics and servers.
pub const IMU: (&str, &str) = ("sensor_msgs", "Imu");
pub const ATTITUDE: (&str, &str) = ("tiltcal_msgs", "Attitude");
pub const STAND_REFERENCE: (&str, &str) = ("tiltcal_msgs", "StandReference");
pub const STRING: (&str, &str) = ("std_msgs", "String");
pub const TRIGGER: (&str, &str) = ("std_srvs", "Trigger");
pub const RECORD_STATION: (&str, &str) = ("tiltcal_msgs", "RecordStation");
pub const MOVE_TO: (&str, &str) = ("tiltcal_msgs", "MoveTo");

/// DiagnosticStatus levels.
pub mod level {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
    pub const STALE: u8 = 3;
}

impl Time {
    pub fn from_nanos(nanos: i64) -> Self {
        Time {
            sec: nanos.div_euclid(1_000_000_000) as i32,
            nanosec: nanos.rem_euclid(1_000_000_000) as u32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Field names of a struct in serialisation (wire) order.
    fn fields<T: Serialize + Default>() -> Vec<String> {
        match serde_yaml::to_value(T::default()).unwrap() {
            serde_yaml::Value::Mapping(m) => {
                m.keys().map(|k| k.as_str().unwrap().to_string()).collect()
            }
            _ => panic!("not a struct"),
        }
    }

    /// Field names and types of a `.msg` section, comments and constants dropped.
    fn parse(text: &str) -> Vec<(String, String)> {
        text.lines()
            .map(|l| l.split('#').next().unwrap().trim())
            .filter(|l| !l.is_empty() && !l.contains('='))
            .map(|l| {
                let mut it = l.split_whitespace();
                (
                    it.next().unwrap().to_string(),
                    it.next().unwrap().to_string(),
                )
            })
            .map(|(t, n)| (n, t))
            .collect()
    }

    fn rust_type_matches(msg_type: &str, value: &serde_yaml::Value) -> bool {
        use serde_yaml::Value as Y;
        match msg_type {
            "float64" => matches!(value, Y::Number(n) if n.is_f64()),
            "uint8" | "byte" | "uint32" | "int32" => {
                matches!(value, Y::Number(n) if n.is_u64() || n.is_i64())
            }
            "bool" => matches!(value, Y::Bool(_)),
            "string" => matches!(value, Y::String(_)),
            t if t.ends_with("[]") => matches!(value, Y::Sequence(_)),
            t if t.ends_with(']') => {
                let n: usize = t[t.find('[').unwrap() + 1..t.len() - 1].parse().unwrap();
                matches!(value, Y::Sequence(s) if s.len() == n)
            }
            _ => matches!(value, Y::Mapping(_)), // a nested message
        }
    }

    fn check<T: Serialize + Default>(msg_text: &str) {
        let want = parse(msg_text);
        let have = fields::<T>();
        let names: Vec<&String> = want.iter().map(|w| &w.0).collect();
        assert_eq!(
            have.iter().collect::<Vec<_>>(),
            names,
            "{}",
            std::any::type_name::<T>()
        );
        let value = serde_yaml::to_value(T::default()).unwrap();
        for (name, ty) in want {
            assert!(
                rust_type_matches(&ty, &value[name.as_str()]),
                "{}: field {name} is not a {ty}",
                std::any::type_name::<T>()
            );
        }
    }

    fn file(rel: &str) -> String {
        std::fs::read_to_string(format!("{}/msg/{rel}", env!("CARGO_MANIFEST_DIR"))).unwrap()
    }

    fn srv(rel: &str) -> (String, String) {
        let text = file(rel);
        let (req, resp) = text.split_once("\n---\n").expect("a .srv has ---");
        (req.to_string(), resp.to_string())
    }

    #[test]
    fn our_interfaces_match_their_files() {
        check::<Attitude>(&file("msg/Attitude.msg"));
        check::<StandReference>(&file("msg/StandReference.msg"));
        let (req, resp) = srv("srv/RecordStation.srv");
        check::<RecordStationRequest>(&req);
        check::<RecordStationResponse>(&resp);
        let (req, resp) = srv("srv/MoveTo.srv");
        check::<MoveToRequest>(&req);
        check::<MoveToResponse>(&resp);
        let cmake = file("CMakeLists.txt");
        for f in [
            "msg/Attitude.msg",
            "msg/StandReference.msg",
            "srv/RecordStation.srv",
            "srv/MoveTo.srv",
        ] {
            assert!(cmake.contains(f), "CMakeLists.txt lacks {f}");
        }
    }

    #[test]
    fn standard_interfaces_match_ros2() {
        // As in ROS 2 Jazzy's common_interfaces, rcl_interfaces and std_srvs.
        check::<Time>("int32 sec\nuint32 nanosec");
        check::<Header>("builtin_interfaces/Time stamp\nstring frame_id");
        check::<Imu>(
            "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance",
        );
        check::<TriggerRequest>("uint8 structure_needs_at_least_one_member");
        check::<TriggerResponse>("bool success\nstring message");
        check::<KeyValue>("string key\nstring value");
        check::<DiagnosticStatus>(
            "byte OK=0\nbyte level\nstring name\nstring message\nstring hardware_id\ndiagnostic_msgs/KeyValue[] values",
        );
        check::<DiagnosticArray>(
            "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status",
        );
    }
}
