//! DDS set-up shared by the nodes and the clients: the participant (loopback
//! only unless the environment opens it), QoS, names, and the six parameter
//! services, which we serve ourselves so that they work under both service
//! mappings.

use super::args::{Rmw, RosArgs, RosEnv};
use super::params::{ParamAnswer, ParamCall};
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::rcl_interfaces::*;
use ros2_client::{
    Context, Message, Name, Node, NodeName, QosProfile, RmwRequestId, Server, ServiceMapping,
    ServiceTypeName,
};
use rustdds::DomainParticipantBuilder;
use std::net::Ipv4Addr;
use thiserror::Error;

/// What can go wrong setting up DDS.
#[derive(Debug, Error)]
pub enum DdsError {
    #[error("DDS participant: {0}")]
    Participant(String),
    #[error("ROS context: {0}")]
    Context(String),
    #[error("node: {0}")]
    Node(String),
    #[error("name `{name}`: {reason}")]
    Name { name: String, reason: String },
    #[error("{what}: {source}")]
    Create {
        what: String,
        source: ros2_client::CreateError,
    },
    #[error("{what}: {reason}")]
    Spinner { what: &'static str, reason: String },
}

/// The participant for the resolved domain; on 127.0.0.1 alone when the
/// environment asks for localhost (the default).
pub fn context(env: &RosEnv) -> Result<Context, DdsError> {
    let mut builder = DomainParticipantBuilder::new(env.domain_id);
    if env.localhost_only {
        builder = builder.with_only_networks([Ipv4Addr::LOCALHOST]);
    }
    let participant = builder
        .build()
        .map_err(|e| DdsError::Participant(e.to_string()))?;
    Context::from_domain_participant(participant).map_err(|e| DdsError::Context(e.to_string()))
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

pub fn name(absolute: &str) -> Result<Name, DdsError> {
    let (ns, base) = super::args::split_name(absolute);
    Name::new(&ns, &base).map_err(|e| DdsError::Name {
        name: absolute.into(),
        reason: format!("{e:?}"),
    })
}

pub fn node_name(args: &RosArgs) -> Result<NodeName, DdsError> {
    let ns = if args.namespace.is_empty() {
        "/"
    } else {
        &args.namespace
    };
    NodeName::new(ns, &args.node_name).map_err(|e| DdsError::Name {
        name: args.fully_qualified_node_name(),
        reason: format!("{e:?}"),
    })
}

/// A node with its spinner running (inside a tokio `LocalSet`): graph
/// events, `/clock` and `/rosout` need it.
pub fn spinning_node(
    context: &Context,
    name: NodeName,
    options: ros2_client::NodeOptions,
) -> Result<Node, DdsError> {
    let mut node = context
        .new_node(name, options)
        .map_err(|e| DdsError::Node(e.to_string()))?;
    let spinner = node.spinner().map_err(|e| DdsError::Spinner {
        what: "spinner",
        reason: format!("{e:?}"),
    })?;
    tokio::task::spawn_local(spinner.spin());
    Ok(node)
}

/// A service server with ROS 2's services QoS.
pub fn server<Req, Resp>(
    node: &mut Node,
    mapping: ServiceMapping,
    absolute_name: &str,
    (package, type_name): (&str, &str),
) -> Result<Server<Req, Resp>, DdsError>
where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    node.create_server(
        mapping,
        &name(absolute_name)?,
        &ServiceTypeName::new(package, type_name),
        service_qos(),
        service_qos(),
    )
    .map_err(|source| DdsError::Create {
        what: format!("service {absolute_name}"),
        source,
    })
}

/// Sends a reply, logging (not failing) if the transport refuses.
pub fn reply<Req: Message + 'static, Resp: Message + 'static>(
    server: &Server<Req, Resp>,
    id: RmwRequestId,
    response: Resp,
) {
    if let Err(e) = server.send_response(id, response) {
        eprintln!("tiltcal: cannot send a service reply: {e:?}");
    }
}

/// The six rcl_interfaces parameter services of one node.
pub struct ParameterServices {
    get: Server<GetParametersRequest, GetParametersResponse>,
    set: Server<SetParametersRequest, SetParametersResponse>,
    set_atomically: Server<SetParametersRequest, SetParametersAtomicallyResponse>,
    list: Server<ListParametersRequest, ListParametersResponse>,
    describe: Server<DescribeParametersRequest, DescribeParametersResponse>,
    types: Server<GetParameterTypesRequest, GetParameterTypesResponse>,
}

impl ParameterServices {
    pub fn new(node: &mut Node, fq_node: &str, mapping: ServiceMapping) -> Result<Self, DdsError> {
        let p = "rcl_interfaces";
        let n = |s: &str| format!("{fq_node}/{s}");
        Ok(Self {
            get: server(node, mapping, &n("get_parameters"), (p, "GetParameters"))?,
            set: server(node, mapping, &n("set_parameters"), (p, "SetParameters"))?,
            set_atomically: server(
                node,
                mapping,
                &n("set_parameters_atomically"),
                (p, "SetParametersAtomically"),
            )?,
            list: server(node, mapping, &n("list_parameters"), (p, "ListParameters"))?,
            describe: server(
                node,
                mapping,
                &n("describe_parameters"),
                (p, "DescribeParameters"),
            )?,
            types: server(
                node,
                mapping,
                &n("get_parameter_types"),
                (p, "GetParameterTypes"),
            )?,
        })
    }

    /// The requests of all six services as one stream, for one select arm.
    pub fn requests(&self) -> futures::stream::LocalBoxStream<'_, (RmwRequestId, ParamCall)> {
        use futures::StreamExt;
        fn each<'a, Req, Resp>(
            server: &'a Server<Req, Resp>,
            wrap: fn(Req) -> ParamCall,
        ) -> futures::stream::LocalBoxStream<'a, (RmwRequestId, ParamCall)>
        where
            Req: Message + Clone + 'static,
            Resp: Message + 'static,
        {
            server
                .receive_request_stream()
                .filter_map(move |r| async move { r.ok().map(|(id, req)| (id, wrap(req))) })
                .boxed_local()
        }
        futures::stream::select_all([
            each(&self.get, ParamCall::Get),
            each(&self.set, ParamCall::Set),
            each(&self.set_atomically, ParamCall::SetAtomically),
            each(&self.list, ParamCall::List),
            each(&self.describe, ParamCall::Describe),
            each(&self.types, ParamCall::Types),
        ])
        .boxed_local()
    }

    /// Sends an answer on the service it belongs to.
    pub fn send(&self, id: RmwRequestId, answer: ParamAnswer) {
        match answer {
            ParamAnswer::Get(r) => reply(&self.get, id, r),
            ParamAnswer::Set(r) => reply(&self.set, id, r),
            ParamAnswer::SetAtomically(r) => reply(&self.set_atomically, id, r),
            ParamAnswer::List(r) => reply(&self.list, id, r),
            ParamAnswer::Describe(r) => reply(&self.describe, id, r),
            ParamAnswer::Types(r) => reply(&self.types, id, r),
        }
    }
}
