//! Creating a context and a node the way every lfgp node does: environment, `--ros-args`,
//! validated parameters, logging, sim time, parameter services, then typed topics and services.

use crate::args::{LogLevel, RosArgs};
use crate::clock::NodeClock;
use crate::error::{Error, Result};
use crate::names::NodeIdentity;
use crate::params::{ParamSpec, Params};
use crate::qos;
use lfgp_msgs::{RosMessage, RosService};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::{Context, MessageTypeName, Name, NodeName, NodeOptions, QosProfile, ServiceMapping, ServiceTypeName};
use std::net::{IpAddr, Ipv4Addr};

/// How far DDS discovery reaches, from `ROS_AUTOMATIC_DISCOVERY_RANGE` (or the older
/// `ROS_LOCALHOST_ONLY=1`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// Only this host: traffic stays on 127.0.0.1.
    Localhost,
    /// The local network (the ROS 2 default).
    Subnet,
}

/// The DDS settings ROS takes from the environment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DdsConfig {
    /// `ROS_DOMAIN_ID`, 0 by default.
    pub domain_id: u16,
    /// Discovery range.
    pub range: DiscoveryRange,
}

/// The highest domain id whose RTPS ports fit below 65535 with the standard port mapping.
pub const MAX_DOMAIN_ID: u16 = 232;

impl DdsConfig {
    /// Reads `ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE` and `ROS_LOCALHOST_ONLY`.
    pub fn from_env() -> Result<DdsConfig> {
        Self::from_vars(|name| std::env::var(name).ok())
    }

    /// Like [`DdsConfig::from_env`], with `range` where neither variable sets one (for nodes
    /// private to one process, which nothing outside needs to discover).
    pub fn from_env_or_range(range: DiscoveryRange) -> Result<DdsConfig> {
        Self::from_vars_or_range(|name| std::env::var(name).ok(), range)
    }

    /// Like [`DdsConfig::from_env`], with the variables supplied by `get`.
    pub fn from_vars(get: impl Fn(&str) -> Option<String>) -> Result<DdsConfig> {
        Self::from_vars_or_range(get, DiscoveryRange::Subnet)
    }

    /// Like [`DdsConfig::from_env_or_range`], with the variables supplied by `get`.
    pub fn from_vars_or_range(get: impl Fn(&str) -> Option<String>, default_range: DiscoveryRange) -> Result<DdsConfig> {
        let domain_id = match get("ROS_DOMAIN_ID").map(|v| v.trim().to_string()).filter(|v| !v.is_empty()) {
            None => 0,
            Some(v) => v.parse::<u16>().ok().filter(|d| *d <= MAX_DOMAIN_ID).ok_or(Error::Env {
                name: "ROS_DOMAIN_ID",
                value: v,
                allowed: "an integer from 0 to 232",
            })?,
        };
        let range = match get("ROS_AUTOMATIC_DISCOVERY_RANGE").map(|v| v.trim().to_ascii_uppercase()).filter(|v| !v.is_empty()) {
            Some(v) if v == "LOCALHOST" => DiscoveryRange::Localhost,
            // ros2-client cannot turn discovery off; staying on loopback is the closest it gets.
            Some(v) if v == "OFF" => {
                log::warn!("ROS_AUTOMATIC_DISCOVERY_RANGE=OFF is treated as LOCALHOST (ros2-client cannot disable discovery)");
                DiscoveryRange::Localhost
            }
            Some(v) if v == "SUBNET" || v == "SYSTEM_DEFAULT" => DiscoveryRange::Subnet,
            Some(v) => {
                return Err(Error::Env {
                    name: "ROS_AUTOMATIC_DISCOVERY_RANGE",
                    value: v,
                    allowed: "LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT",
                });
            }
            None if get("ROS_LOCALHOST_ONLY").is_some_and(|v| v.trim() == "1") => DiscoveryRange::Localhost,
            None if get("ROS_LOCALHOST_ONLY").is_some_and(|v| !v.trim().is_empty()) => DiscoveryRange::Subnet,
            None => default_range,
        };
        Ok(DdsConfig { domain_id, range })
    }

    /// Creates the DDS participant and the ROS context on it.
    pub fn context(&self) -> Result<Context> {
        let mut builder = DomainParticipantBuilder::new(self.domain_id);
        if self.range == DiscoveryRange::Localhost {
            builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
        }
        let participant =
            builder.build().map_err(|e| Error::Dds(format!("cannot create participant on domain {}: {e:?}", self.domain_id)))?;
        Context::from_domain_participant(participant).map_err(|e| Error::Dds(format!("cannot create ROS context: {e:?}")))
    }
}

/// What a node is, before the command line is applied.
#[derive(Clone, Debug)]
pub struct NodeSpec {
    /// Default base name, e.g. `sim`.
    pub name: String,
    /// Default namespace, `/lfgp` for the suite.
    pub namespace: String,
    /// Declared parameters (without `use_sim_time`, which every node has).
    pub params: Vec<ParamSpec>,
}

impl NodeSpec {
    /// A node in the suite's default namespace `/lfgp`.
    pub fn new(name: &str, params: Vec<ParamSpec>) -> NodeSpec {
        NodeSpec { name: name.into(), namespace: "/lfgp".into(), params }
    }
}

/// A running node: a ros2-client node with its resolved identity, parameters and clock. The
/// parameter services and graph bookkeeping run on the tokio runtime it was started on.
pub struct RosNode {
    /// The underlying ros2-client node, for anything this wrapper does not cover.
    pub node: ros2_client::Node,
    identity: NodeIdentity,
    args: RosArgs,
    params: Params,
    clock: NodeClock,
    /// Ends the parameter services' task with the node.
    _param_services: crate::param_services::ServicesGuard,
}

impl RosNode {
    /// Resolves names and parameters, then creates the node on `context`, attaches `/rosout`,
    /// starts the parameter services and, with `use_sim_time`, the `/clock` subscription.
    /// Must be called inside a tokio runtime. Nothing is created when a parameter is wrong.
    pub fn start(context: &Context, spec: NodeSpec, args: RosArgs) -> Result<RosNode> {
        let identity = NodeIdentity::resolve(&spec.namespace, &spec.name, &args)?;
        let mut specs = spec.params;
        specs.push(ParamSpec::bool("use_sim_time", false, "stamp with /clock (rosgraph_msgs/Clock) time instead of the system clock"));
        let params = Params::resolve(specs, &args, &identity)?;

        // The parameter services are this crate's (param_services), not ros2-client's, which
        // describe nothing and know no ranges or read-only flags.
        let options = NodeOptions::new().enable_rosout(args.rosout_logs.unwrap_or(true)).start_parameter_services(false);

        let node_name = NodeName::new(&identity.namespace, &identity.name).map_err(|e| Error::Name(format!("{e:?}")))?;
        let mut node = context
            .new_node(node_name, options)
            .map_err(|e| Error::Dds(format!("cannot create node {}: {e:?}", identity.fully_qualified_name())))?;
        crate::logging::attach_rosout(node.logging_handle(), identity.fully_qualified_name().trim_start_matches('/').replace('/', "."));
        let spinner = node.spinner().map_err(|e| Error::Dds(format!("cannot start the node's spinner: {e:?}")))?;
        tokio::spawn(async move {
            if let Err(e) = spinner.spin().await {
                log::error!("node spinner stopped: {e:?}");
            }
        });

        let clock = if params.bool("use_sim_time") { NodeClock::simulated() } else { NodeClock::system() };
        let param_services =
            crate::param_services::serve(&mut node, context, &identity.fully_qualified_name(), params.clone(), clock.clone())?;
        let mut this = RosNode { node, identity, args, params, clock, _param_services: param_services };
        if this.clock.is_simulated() {
            this.start_clock_subscription()?;
        }
        Ok(this)
    }

    fn start_clock_subscription(&mut self) -> Result<()> {
        use futures::StreamExt as _;
        let sub = self.subscription::<lfgp_msgs::rosgraph_msgs::msg::Clock>("/clock", qos::clock())?;
        let clock = self.clock.clone();
        tokio::spawn(async move {
            let mut stream = Box::pin(sub.async_stream());
            while let Some(item) = stream.next().await {
                match item {
                    Ok((msg, _)) => clock.set_sim_time(&msg.clock),
                    Err(e) => log::warn!("/clock receive error: {e:?}"),
                }
            }
        });
        Ok(())
    }

    /// The node's resolved namespace and name.
    pub fn identity(&self) -> &NodeIdentity {
        &self.identity
    }

    /// The node's parameters (live: `ros2 param set` on dynamic ones shows here).
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The node's clock (simulated when `use_sim_time` is set).
    pub fn clock(&self) -> &NodeClock {
        &self.clock
    }

    /// The ROS arguments the node was started with.
    pub fn args(&self) -> &RosArgs {
        &self.args
    }

    /// Resolves a topic or service name: namespace, `~`, then remaps.
    pub fn resolve(&self, name: &str) -> Result<String> {
        self.identity.resolve_topic(name, &self.args)
    }

    fn ros_name(&self, name: &str) -> Result<Name> {
        let full = self.resolve(name)?;
        Name::parse(&full).map_err(|e| Error::Name(format!("invalid topic name '{full}': {e:?}")))
    }

    fn topic<M: RosMessage>(&mut self, name: &str, qos: &QosProfile) -> Result<ros2_client::dds::rustdds::Topic> {
        let ros_name = self.ros_name(name)?;
        self.node
            .create_topic(&ros_name, MessageTypeName::new(M::package(), M::name()), qos)
            .map_err(|e| Error::Dds(format!("cannot create topic {name}: {e:?}")))
    }

    /// A publisher of `M` on a (resolved) topic with an explicit QoS profile.
    pub fn publisher<M: RosMessage + ros2_client::Message>(&mut self, name: &str, qos: QosProfile) -> Result<ros2_client::Publisher<M>> {
        let topic = self.topic::<M>(name, &qos)?;
        self.node.create_publisher(&topic, Some(qos)).map_err(|e| Error::Dds(format!("cannot publish {name}: {e:?}")))
    }

    /// A subscription to `M` on a (resolved) topic with an explicit QoS profile.
    pub fn subscription<M: RosMessage + ros2_client::Message>(
        &mut self,
        name: &str,
        qos: QosProfile,
    ) -> Result<ros2_client::Subscription<M>> {
        let topic = self.topic::<M>(name, &qos)?;
        self.node.create_subscription(&topic, Some(qos)).map_err(|e| Error::Dds(format!("cannot subscribe to {name}: {e:?}")))
    }

    /// The resolved service name and the ROS type name of `S`.
    fn service<S: RosService>(&self, name: &str) -> Result<(Name, ServiceTypeName)> {
        let mut parts = S::TYPE_NAME.split('/');
        let package = parts.next().unwrap_or_default();
        let type_name = parts.next_back().unwrap_or_default();
        Ok((self.ros_name(name)?, ServiceTypeName::new(package, type_name)))
    }

    /// A service server (Fast DDS "enhanced" mapping, Jazzy's default RMW).
    pub fn server<S: RosService>(&mut self, name: &str) -> Result<ros2_client::Server<S::Request, S::Response>>
    where
        S::Request: ros2_client::Message,
        S::Response: ros2_client::Message,
    {
        let (ros_name, type_name) = self.service::<S>(name)?;
        self.node
            .create_server(ServiceMapping::Enhanced, &ros_name, &type_name, qos::ros_default(), qos::ros_default())
            .map_err(|e| Error::Dds(format!("cannot serve {name}: {e:?}")))
    }

    /// A service client (Fast DDS "enhanced" mapping, Jazzy's default RMW).
    pub fn client<S: RosService>(&mut self, name: &str) -> Result<ros2_client::Client<S::Request, S::Response>>
    where
        S::Request: ros2_client::Message,
        S::Response: ros2_client::Message,
    {
        let (ros_name, type_name) = self.service::<S>(name)?;
        self.node
            .create_client(ServiceMapping::Enhanced, &ros_name, &type_name, qos::ros_default(), qos::ros_default())
            .map_err(|e| Error::Dds(format!("cannot call {name}: {e:?}")))
    }
}

/// Parses the process's command line into application and ROS arguments, installs the logger at
/// `--log-level` and sets the allocator's thresholds ([`crate::allocator`]). Returns the
/// application arguments, program name first.
pub fn init_from_env_args() -> Result<(Vec<String>, RosArgs)> {
    crate::allocator::keep_freed_blocks();
    let mut all = std::env::args();
    let program = all.next().unwrap_or_default();
    let (mut app, ros) = RosArgs::split(all)?;
    app.insert(0, program);
    crate::logging::init(ros.log_level.unwrap_or(LogLevel::Info), ros.stdout_logs.unwrap_or(true));
    Ok((app, ros))
}

/// Waits until `client`'s service has a server matched both ways, for at most `limit`; false if
/// none appeared. ros2-client's own `wait_for_service` re-checks only when a graph event reaches
/// it through a channel of eight that drops events when full, so on a busy graph (a node with
/// parameter services declares a dozen entities at once) it can miss the match and wait forever.
/// Each short wait here starts by reading the current match state, so a dropped event costs at
/// most one slice.
pub async fn wait_for_service<Q, A>(client: &ros2_client::Client<Q, A>, node: &ros2_client::Node, limit: std::time::Duration) -> bool
where
    Q: ros2_client::Message + 'static,
    A: ros2_client::Message + 'static,
{
    const SLICE: std::time::Duration = std::time::Duration::from_millis(200);
    let deadline = tokio::time::Instant::now() + limit;
    loop {
        let now = tokio::time::Instant::now();
        if now >= deadline {
            return false;
        }
        let slice = SLICE.min(deadline - now);
        if tokio::time::timeout(slice, client.wait_for_service(node)).await.is_ok() {
            return true;
        }
    }
}

/// Resolves when the process receives SIGINT or SIGTERM, so nodes can finish cleanly.
pub async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    match (signal(SignalKind::interrupt()), signal(SignalKind::terminate())) {
        (Ok(mut int), Ok(mut term)) => {
            tokio::select! {
                _ = int.recv() => log::info!("SIGINT received, shutting down"),
                _ = term.recv() => log::info!("SIGTERM received, shutting down"),
            }
        }
        _ => {
            log::warn!("cannot install signal handlers; only Ctrl-C via tokio will stop the node");
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vars(list: &'static [(&'static str, &'static str)]) -> impl Fn(&str) -> Option<String> {
        move |name| list.iter().find(|(k, _)| *k == name).map(|(_, v)| v.to_string())
    }

    #[test]
    fn environment_decides_domain_and_range() {
        assert_eq!(DdsConfig::from_vars(vars(&[])).unwrap(), DdsConfig { domain_id: 0, range: DiscoveryRange::Subnet });
        let c = DdsConfig::from_vars(vars(&[("ROS_DOMAIN_ID", "42"), ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")])).unwrap();
        assert_eq!(c, DdsConfig { domain_id: 42, range: DiscoveryRange::Localhost });
        let c = DdsConfig::from_vars(vars(&[("ROS_LOCALHOST_ONLY", "1")])).unwrap();
        assert_eq!(c.range, DiscoveryRange::Localhost);
        let c = DdsConfig::from_vars(vars(&[("ROS_LOCALHOST_ONLY", "1"), ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")])).unwrap();
        assert_eq!(c.range, DiscoveryRange::Subnet, "the newer variable wins");
        let err = DdsConfig::from_vars(vars(&[("ROS_DOMAIN_ID", "300")])).unwrap_err().to_string();
        assert!(err.contains("ROS_DOMAIN_ID=300") && err.contains("0 to 232"), "{err}");
        assert!(DdsConfig::from_vars(vars(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "moon")])).is_err());
    }

    #[test]
    fn a_default_range_applies_only_where_no_variable_sets_one() {
        let local = DiscoveryRange::Localhost;
        assert_eq!(DdsConfig::from_vars_or_range(vars(&[]), local).unwrap().range, local);
        assert_eq!(DdsConfig::from_vars_or_range(vars(&[("ROS_LOCALHOST_ONLY", " ")]), local).unwrap().range, local);
        for set in [&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")][..], &[("ROS_LOCALHOST_ONLY", "0")][..]] {
            assert_eq!(DdsConfig::from_vars_or_range(vars(set), local).unwrap().range, DiscoveryRange::Subnet, "{set:?}");
        }
    }
}
