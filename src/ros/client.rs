//! A client side for tiltcal's services and topics, for the `tiltcal`
//! command line (sequence, demo) and the benchmarks. Must run inside a tokio
//! `LocalSet` (the node's spinner is spawned there).

use super::args::RosEnv;
use super::dds;
use super::dds::DdsError;
use super::msgs::*;
use ros2_client::{
    Client, Context, Message, MessageTypeName, Node, NodeName, NodeOptions, ServiceTypeName,
};
use std::time::Duration;
use thiserror::Error;

/// What can go wrong talking to the stack.
#[derive(Debug, Error)]
pub enum ClientError {
    #[error(transparent)]
    Dds(#[from] DdsError),
    #[error("{service}: no server within {seconds:.0} s")]
    NoServer { service: String, seconds: f64 },
    #[error("{service}: no reply within {seconds:.1} s")]
    NoReply { service: String, seconds: f64 },
    #[error("{service}: {reason}")]
    Call { service: String, reason: String },
}

/// One participant and node for a tool talking to the stack.
pub struct RosClient {
    _context: Context,
    pub node: Node,
    pub mapping: ros2_client::ServiceMapping,
}

/// A typed service client that knows its name.
pub struct Service<Req: Message, Resp: Message> {
    pub name: String,
    client: Client<Req, Resp>,
    ready: std::cell::Cell<bool>,
}

impl RosClient {
    pub fn new(env: &RosEnv, node_name: &str) -> Result<Self, ClientError> {
        let context = dds::context(env)?;
        let name = NodeName::new("/", node_name).map_err(|e| DdsError::Name {
            name: node_name.into(),
            reason: format!("{e:?}"),
        })?;
        let options = NodeOptions::new()
            .enable_rosout(false)
            .start_parameter_services(false);
        let node = dds::spinning_node(&context, name, options)?;
        Ok(Self {
            _context: context,
            node,
            mapping: dds::service_mapping(env),
        })
    }

    /// A client of `absolute_name`, of the service type `(package, type)`.
    pub fn service<Req, Resp>(
        &mut self,
        absolute_name: &str,
        (package, type_name): (&str, &str),
    ) -> Result<Service<Req, Resp>, ClientError>
    where
        Req: Message + Clone + 'static,
        Resp: Message + 'static,
    {
        let client = self
            .node
            .create_client::<Req, Resp>(
                self.mapping,
                &dds::name(absolute_name)?,
                &ServiceTypeName::new(package, type_name),
                dds::service_qos(),
                dds::service_qos(),
            )
            .map_err(|source| DdsError::Create {
                what: format!("client {absolute_name}"),
                source,
            })?;
        Ok(Service {
            name: absolute_name.to_string(),
            client,
            ready: std::cell::Cell::new(false),
        })
    }

    pub fn subscribe<M>(
        &mut self,
        absolute_name: &str,
        package: &str,
        type_name: &str,
        reliable: bool,
        depth: usize,
    ) -> Result<ros2_client::Subscription<M>, ClientError>
    where
        M: for<'de> serde::Deserialize<'de> + 'static,
    {
        let qos = dds::qos(reliable, depth, false);
        let topic = self
            .node
            .create_topic(
                &dds::name(absolute_name)?,
                MessageTypeName::new(package, type_name),
                &qos,
            )
            .map_err(|source| DdsError::Create {
                what: format!("topic {absolute_name}"),
                source,
            })?;
        Ok(self
            .node
            .create_subscription::<M>(&topic, Some(qos))
            .map_err(|source| DdsError::Create {
                what: format!("subscription {absolute_name}"),
                source,
            })?)
    }
}

impl<Req: Message + Clone + 'static, Resp: Message + 'static> Service<Req, Resp> {
    /// Waits for the server (up to `timeout`), then calls it once. Not
    /// resent: the services of tiltcal answer when the work is done.
    pub async fn call(
        &self,
        node: &Node,
        request: Req,
        timeout: Duration,
    ) -> Result<Resp, ClientError> {
        if !self.ready.get() {
            // Asked again every half second: ros2-client's wait reads graph
            // events from a small channel, and under load the one it waits
            // for can be dropped; a new wait starts from the current matches.
            let deadline = tokio::time::Instant::now() + timeout;
            loop {
                if tokio::time::timeout(
                    Duration::from_millis(500),
                    self.client.wait_for_service(node),
                )
                .await
                .is_ok()
                {
                    break;
                }
                if tokio::time::Instant::now() >= deadline {
                    return Err(ClientError::NoServer {
                        service: self.name.clone(),
                        seconds: timeout.as_secs_f64(),
                    });
                }
            }
            // The server may not yet have matched our reply reader.
            tokio::time::sleep(Duration::from_millis(300)).await;
            self.ready.set(true);
        }
        match tokio::time::timeout(timeout, self.client.async_call_service(request)).await {
            Ok(Ok(r)) => Ok(r),
            Ok(Err(e)) => Err(ClientError::Call {
                service: self.name.clone(),
                reason: format!("{e:?}"),
            }),
            Err(_) => Err(ClientError::NoReply {
                service: self.name.clone(),
                seconds: timeout.as_secs_f64(),
            }),
        }
    }
}

/// The services a stand sequence uses.
pub struct StandServices {
    pub move_to: Service<MoveToRequest, MoveToResponse>,
    pub record: Service<RecordStationRequest, RecordStationResponse>,
    pub refit: Service<TriggerRequest, TriggerResponse>,
    /// The recorder's parameters (rcl_interfaces).
    pub get_parameters: Service<
        ros2_client::rcl_interfaces::GetParametersRequest,
        ros2_client::rcl_interfaces::GetParametersResponse,
    >,
    pub set_parameters: Service<
        ros2_client::rcl_interfaces::SetParametersRequest,
        ros2_client::rcl_interfaces::SetParametersResponse,
    >,
}

impl StandServices {
    pub fn new(client: &mut RosClient, move_to: &str, recorder: &str) -> Result<Self, ClientError> {
        let parameters = |s: &str| format!("{recorder}/{s}");
        Ok(Self {
            move_to: client.service(move_to, MOVE_TO)?,
            record: client.service(&format!("{recorder}/record_station"), RECORD_STATION)?,
            refit: client.service(&format!("{recorder}/refit"), TRIGGER)?,
            get_parameters: client.service(
                &parameters("get_parameters"),
                ("rcl_interfaces", "GetParameters"),
            )?,
            set_parameters: client.service(
                &parameters("set_parameters"),
                ("rcl_interfaces", "SetParameters"),
            )?,
        })
    }
}
