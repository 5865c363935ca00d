//! DDS set-up shared by the nodes: the participant (loopback only unless the
//! environment opens it), QoS, names, and the parameter services, which we
//! serve ourselves so that they work under both service mappings.

use super::args::{ParamValue, Rmw, RosArgs, RosEnv};
use ros2_client::parameters::raw;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::rcl_interfaces::*;
use ros2_client::{
    Context, Name, Node, NodeName, ParameterValue, QosProfile, RmwRequestId, Server,
    ServiceMapping, ServiceTypeName,
};
use rustdds::DomainParticipantBuilder;
use std::net::Ipv4Addr;

/// The participant for the resolved domain; on 127.0.0.1 alone when the
/// environment asks for localhost (the default).
pub fn context(env: &RosEnv) -> Result<Context, String> {
    let mut builder = DomainParticipantBuilder::new(env.domain_id);
    if env.localhost_only {
        builder = builder.with_only_networks([Ipv4Addr::LOCALHOST]);
    }
    let participant = builder
        .build()
        .map_err(|e| format!("DDS participant: {e}"))?;
    Context::from_domain_participant(participant).map_err(|e| format!("ROS context: {e}"))
}

pub fn service_mapping(env: &RosEnv) -> ServiceMapping {
    match env.rmw {
        Rmw::FastRtps => ServiceMapping::Enhanced,
        Rmw::CycloneDds => ServiceMapping::Cyclone,
    }
}

pub fn qos(reliable: bool, depth: usize, transient_local: bool) -> QosProfile {
    let base = QosProfile::subscription_default().history(History::KeepLast { depth });
    let base = if reliable {
        base.reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
    } else {
        base.reliability(Reliability::BestEffort)
    };
    if transient_local {
        base.durability(Durability::TransientLocal)
    } else {
        base.durability(Durability::Volatile)
    }
}

/// ROS 2's services profile: reliable, volatile, keep last 10.
pub fn service_qos() -> QosProfile {
    qos(true, 10, false)
}

pub fn name(absolute: &str) -> Result<Name, String> {
    let (ns, base) = super::args::split_name(absolute);
    Name::new(&ns, &base).map_err(|e| format!("name `{absolute}`: {e:?}"))
}

pub fn node_name(args: &RosArgs) -> Result<NodeName, String> {
    let ns = if args.namespace.is_empty() {
        "/"
    } else {
        &args.namespace
    };
    NodeName::new(ns, &args.node_name)
        .map_err(|e| format!("node name `{}`: {e:?}", args.fully_qualified_node_name()))
}

pub fn to_ros(v: &ParamValue) -> ParameterValue {
    match v {
        ParamValue::Bool(b) => ParameterValue::Boolean(*b),
        ParamValue::Integer(i) => ParameterValue::Integer(*i),
        ParamValue::Double(d) => ParameterValue::Double(*d),
        ParamValue::String(s) => ParameterValue::String(s.clone()),
        ParamValue::BoolArray(a) => ParameterValue::BooleanArray(a.clone()),
        ParamValue::IntegerArray(a) => ParameterValue::IntegerArray(a.clone()),
        ParamValue::DoubleArray(a) => ParameterValue::DoubleArray(a.clone()),
        ParamValue::StringArray(a) => ParameterValue::StringArray(a.clone()),
    }
}

pub fn from_ros(v: &ParameterValue) -> Option<ParamValue> {
    Some(match v {
        ParameterValue::Boolean(b) => ParamValue::Bool(*b),
        ParameterValue::Integer(i) => ParamValue::Integer(*i),
        ParameterValue::Double(d) => ParamValue::Double(*d),
        ParameterValue::String(s) => ParamValue::String(s.clone()),
        ParameterValue::BooleanArray(a) => ParamValue::BoolArray(a.clone()),
        ParameterValue::IntegerArray(a) => ParamValue::IntegerArray(a.clone()),
        ParameterValue::DoubleArray(a) => ParamValue::DoubleArray(a.clone()),
        ParameterValue::StringArray(a) => ParamValue::StringArray(a.clone()),
        _ => return None,
    })
}

/// A declared parameter: what `describe_parameters` tells.
#[derive(Debug, Clone)]
pub struct ParamSpec {
    pub name: &'static str,
    pub default: ParamValue,
    pub description: &'static str,
    /// Fixed after start (QoS, for example).
    pub read_only: bool,
    /// Inclusive range for numbers.
    pub range: Option<(f64, f64)>,
}

impl ParamSpec {
    pub fn new(
        name: &'static str,
        default: ParamValue,
        description: &'static str,
        read_only: bool,
        range: Option<(f64, f64)>,
    ) -> Self {
        Self {
            name,
            default,
            description,
            read_only,
            range,
        }
    }

    /// Checks a value against type and range; integers are accepted for doubles.
    pub fn check(&self, value: &ParamValue) -> Result<ParamValue, String> {
        let value = match (&self.default, value) {
            (ParamValue::Double(_), ParamValue::Integer(i)) => ParamValue::Double(*i as f64),
            (a, b) if std::mem::discriminant(a) == std::mem::discriminant(b) => b.clone(),
            (a, b) => {
                return Err(format!(
                    "`{}` is a {}, not a {}",
                    self.name,
                    a.type_name(),
                    b.type_name()
                ));
            }
        };
        if let (Some((lo, hi)), Some(x)) = (
            self.range,
            match &value {
                ParamValue::Double(d) => Some(*d),
                ParamValue::Integer(i) => Some(*i as f64),
                _ => None,
            },
        ) && !(lo..=hi).contains(&x)
        {
            return Err(format!("`{}` = {x} is outside [{lo}, {hi}]", self.name));
        }
        Ok(value)
    }

    fn descriptor(&self) -> raw::ParameterDescriptor {
        let (floating_point_range, integer_range) = match (self.range, &self.default) {
            (Some((lo, hi)), ParamValue::Double(_)) => (
                vec![raw::FloatingPointRange {
                    from_value: lo,
                    to_value: hi,
                    step: 0.0,
                }],
                vec![],
            ),
            (Some((lo, hi)), ParamValue::Integer(_)) => (
                vec![],
                vec![raw::IntegerRange {
                    from_value: lo as i64,
                    to_value: hi as i64,
                    step: 0,
                }],
            ),
            _ => (vec![], vec![]),
        };
        raw::ParameterDescriptor {
            name: self.name.to_string(),
            r#type: raw::ParameterValue::from(to_ros(&self.default)).ptype,
            description: self.description.to_string(),
            additional_constraints: String::new(),
            read_only: self.read_only,
            dynamic_typing: false,
            floating_point_range,
            integer_range,
        }
    }
}

/// The six rcl_interfaces parameter services of one node.
pub struct ParameterServices {
    pub get: Server<GetParametersRequest, GetParametersResponse>,
    pub set: Server<SetParametersRequest, SetParametersResponse>,
    pub set_atomically: Server<SetParametersRequest, SetParametersAtomicallyResponse>,
    pub list: Server<ListParametersRequest, ListParametersResponse>,
    pub describe: Server<DescribeParametersRequest, DescribeParametersResponse>,
    pub types: Server<GetParameterTypesRequest, GetParameterTypesResponse>,
}

impl ParameterServices {
    pub fn new(node: &mut Node, fq_node: &str, mapping: ServiceMapping) -> Result<Self, String> {
        let n = |s: &str| name(&format!("{fq_node}/{s}"));
        let t = |s: &str| ServiceTypeName::new("rcl_interfaces", s);
        let e = |e: ros2_client::CreateError| format!("parameter service: {e}");
        Ok(Self {
            get: node
                .create_server(
                    mapping,
                    &n("get_parameters")?,
                    &t("GetParameters"),
                    service_qos(),
                    service_qos(),
                )
                .map_err(e)?,
            set: node
                .create_server(
                    mapping,
                    &n("set_parameters")?,
                    &t("SetParameters"),
                    service_qos(),
                    service_qos(),
                )
                .map_err(e)?,
            set_atomically: node
                .create_server(
                    mapping,
                    &n("set_parameters_atomically")?,
                    &t("SetParametersAtomically"),
                    service_qos(),
                    service_qos(),
                )
                .map_err(e)?,
            list: node
                .create_server(
                    mapping,
                    &n("list_parameters")?,
                    &t("ListParameters"),
                    service_qos(),
                    service_qos(),
                )
                .map_err(e)?,
            describe: node
                .create_server(
                    mapping,
                    &n("describe_parameters")?,
                    &t("DescribeParameters"),
                    service_qos(),
                    service_qos(),
                )
                .map_err(e)?,
            types: node
                .create_server(
                    mapping,
                    &n("get_parameter_types")?,
                    &t("GetParameterTypes"),
                    service_qos(),
                    service_qos(),
                )
                .map_err(e)?,
        })
    }
}

/// What a node does with parameter requests: read from the node's store,
/// and `apply` for changes (validation and side effects, then the store).
pub trait ParameterHost {
    fn specs(&self) -> &[ParamSpec];
    fn node(&self) -> &Node;
    /// Makes a checked value take effect; an error refuses it.
    fn apply(&mut self, name: &str, value: &ParamValue) -> Result<(), String>;

    fn spec(&self, name: &str) -> Option<&ParamSpec> {
        self.specs().iter().find(|s| s.name == name)
    }

    fn get(&self, req: GetParametersRequest) -> GetParametersResponse {
        GetParametersResponse {
            values: req
                .names
                .iter()
                .map(|n| {
                    self.node()
                        .get_parameter(n)
                        .unwrap_or(ParameterValue::NotSet)
                        .into()
                })
                .collect(),
        }
    }

    fn types(&self, req: GetParameterTypesRequest) -> GetParameterTypesResponse {
        GetParameterTypesResponse {
            values: req
                .names
                .iter()
                .map(|n| {
                    raw::ParameterValue::from(
                        self.node()
                            .get_parameter(n)
                            .unwrap_or(ParameterValue::NotSet),
                    )
                    .ptype
                })
                .collect(),
        }
    }

    fn list(&self, _req: ListParametersRequest) -> ListParametersResponse {
        ListParametersResponse {
            result: ListParametersResult {
                names: self.specs().iter().map(|s| s.name.to_string()).collect(),
                prefixes: vec![],
            },
        }
    }

    fn describe(&self, req: DescribeParametersRequest) -> DescribeParametersResponse {
        DescribeParametersResponse {
            values: req
                .names
                .iter()
                .map(|n| match self.spec(n) {
                    Some(s) => s.descriptor(),
                    None => raw::ParameterDescriptor {
                        name: n.clone(),
                        r#type: 0,
                        description: String::new(),
                        additional_constraints: String::new(),
                        read_only: false,
                        dynamic_typing: false,
                        floating_point_range: vec![],
                        integer_range: vec![],
                    },
                })
                .collect(),
        }
    }

    /// Checks one parameter change without applying it.
    fn check(&self, p: &raw::Parameter) -> Result<ParamValue, String> {
        let spec = self
            .spec(&p.name)
            .ok_or_else(|| format!("no parameter `{}`", p.name))?;
        if spec.read_only {
            return Err(format!(
                "`{}` is read-only (set it at start with -p)",
                p.name
            ));
        }
        let value = from_ros(&ParameterValue::from(p.value.clone()))
            .ok_or_else(|| format!("`{}`: no value given", p.name))?;
        spec.check(&value)
    }

    fn set_one(&mut self, p: &raw::Parameter) -> raw::SetParametersResult {
        let result = self
            .check(p)
            .and_then(|v| self.apply(&p.name, &v).map(|_| v))
            .and_then(|v| self.node().set_parameter(&p.name, to_ros(&v)));
        match result {
            Ok(()) => raw::SetParametersResult {
                successful: true,
                reason: String::new(),
            },
            Err(reason) => raw::SetParametersResult {
                successful: false,
                reason,
            },
        }
    }

    fn set(&mut self, req: SetParametersRequest) -> SetParametersResponse {
        SetParametersResponse {
            results: req.parameter.iter().map(|p| self.set_one(p)).collect(),
        }
    }

    fn set_atomically(&mut self, req: SetParametersRequest) -> SetParametersAtomicallyResponse {
        let checked: Result<Vec<ParamValue>, String> =
            req.parameter.iter().map(|p| self.check(p)).collect();
        let result = match checked {
            Err(reason) => raw::SetParametersResult {
                successful: false,
                reason,
            },
            Ok(_) => {
                let mut all = raw::SetParametersResult {
                    successful: true,
                    reason: String::new(),
                };
                for p in &req.parameter {
                    let r = self.set_one(p);
                    if !r.successful {
                        all = r;
                        break;
                    }
                }
                all
            }
        };
        SetParametersAtomicallyResponse { result }
    }
}

/// Sends a reply, logging (not failing) if the transport refuses.
pub fn reply<Req: ros2_client::Message + 'static, Resp: ros2_client::Message + 'static>(
    server: &Server<Req, Resp>,
    id: RmwRequestId,
    response: Resp,
) {
    if let Err(e) = server.send_response(id, response) {
        eprintln!("tiltcal: cannot send a service reply: {e:?}");
    }
}

/// A service server with ROS 2's services QoS.
pub fn server<Req, Resp>(
    node: &mut Node,
    mapping: ServiceMapping,
    absolute_name: &str,
    package: &str,
    type_name: &str,
) -> Result<Server<Req, Resp>, String>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    node.create_server(
        mapping,
        &name(absolute_name)?,
        &ServiceTypeName::new(package, type_name),
        service_qos(),
        service_qos(),
    )
    .map_err(|e| format!("service {absolute_name}: {e}"))
}

/// One request to any of the parameter services.
pub enum ParamRequest {
    Get(RmwRequestId, GetParametersRequest),
    Set(RmwRequestId, SetParametersRequest),
    SetAtomically(RmwRequestId, SetParametersRequest),
    List(RmwRequestId, ListParametersRequest),
    Describe(RmwRequestId, DescribeParametersRequest),
    Types(RmwRequestId, GetParameterTypesRequest),
}

impl ParameterServices {
    /// The requests of all six services as one stream, for one select arm.
    pub fn requests(&self) -> impl futures::stream::FusedStream<Item = ParamRequest> + Unpin + '_ {
        use futures::StreamExt;
        fn each<'a, Req, Resp>(
            server: &'a Server<Req, Resp>,
            wrap: fn(RmwRequestId, Req) -> ParamRequest,
        ) -> futures::stream::LocalBoxStream<'a, ParamRequest>
        where
            Req: ros2_client::Message + Clone + 'static,
            Resp: ros2_client::Message + 'static,
        {
            server
                .receive_request_stream()
                .filter_map(move |r| async move { r.ok().map(|(id, req)| wrap(id, req)) })
                .boxed_local()
        }
        futures::stream::select_all([
            each(&self.get, ParamRequest::Get),
            each(&self.set, ParamRequest::Set),
            each(&self.set_atomically, ParamRequest::SetAtomically),
            each(&self.list, ParamRequest::List),
            each(&self.describe, ParamRequest::Describe),
            each(&self.types, ParamRequest::Types),
        ])
        .fuse()
    }

    /// Answers one request with what `host` says.
    pub fn serve(&self, host: &mut impl ParameterHost, request: ParamRequest) {
        match request {
            ParamRequest::Get(id, r) => reply(&self.get, id, host.get(r)),
            ParamRequest::Set(id, r) => {
                let resp = host.set(r);
                reply(&self.set, id, resp)
            }
            ParamRequest::SetAtomically(id, r) => {
                let resp = host.set_atomically(r);
                reply(&self.set_atomically, id, resp)
            }
            ParamRequest::List(id, r) => reply(&self.list, id, host.list(r)),
            ParamRequest::Describe(id, r) => reply(&self.describe, id, host.describe(r)),
            ParamRequest::Types(id, r) => reply(&self.types, id, host.types(r)),
        }
    }
}
