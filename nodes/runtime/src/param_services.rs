//! The six `rcl_interfaces` parameter services of a node (`list_parameters`, `get_parameters`,
//! `get_parameter_types`, `set_parameters`, `set_parameters_atomically`, `describe_parameters`),
//! served from the node's [`Params`], and `/parameter_events` for every accepted change.
//!
//! ros2-client's own services answer `describe_parameters` with "(description missing, not
//! implemented)", no ranges and `read_only: false`, whatever was declared. These give each
//! parameter the description, range, allowed values and read-only flag that `--help` shows,
//! accept a change only for parameters declared [`ParamSpec::dynamic`], and refuse every other
//! one with the reason. The mapping is Fast DDS's ("enhanced"), as for every service of the suite.

use crate::error::{Error, Result};
use crate::params::{ParamSpec, ParamValue, Params};
use futures::StreamExt as _;
use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces as rcl;
use ros2_client::{Name, Node, Server, ServiceMapping, ServiceTypeName};

/// `ListParameters.Request.DEPTH_RECURSIVE`: no limit on the number of name separators.
const DEPTH_RECURSIVE: u64 = 0;

fn raw_value(value: &ParamValue) -> raw::ParameterValue {
    raw::ParameterValue::from(value.to_ros())
}

fn type_code(value: &ParamValue) -> u8 {
    raw_value(value).ptype
}

/// What `describe_parameters` says of one declared parameter.
pub fn descriptor(spec: &ParamSpec) -> raw::ParameterDescriptor {
    let (mut integer_range, mut floating_point_range) = (Vec::new(), Vec::new());
    if let Some((low, high)) = spec.range {
        match spec.default {
            ParamValue::Int(_) | ParamValue::IntArray(_) => {
                integer_range.push(raw::IntegerRange { from_value: low as i64, to_value: high as i64, step: 0 })
            }
            ParamValue::Double(_) | ParamValue::DoubleArray(_) => {
                floating_point_range.push(raw::FloatingPointRange { from_value: low, to_value: high, step: 0.0 })
            }
            _ => {}
        }
    }
    let mut constraints = Vec::new();
    if !spec.choices.is_empty() {
        let quoted: Vec<String> = spec.choices.iter().map(|c| format!("'{c}'")).collect();
        constraints.push(format!("one of {}", quoted.join(", ")));
    }
    if spec.read_only {
        constraints.push("read-only while the node runs (set it at start with -p or --params-file)".into());
    } else {
        constraints.push("can be set while the node runs".into());
    }
    raw::ParameterDescriptor {
        name: spec.name.clone(),
        r#type: type_code(&spec.default),
        description: spec.description.clone(),
        additional_constraints: constraints.join("; "),
        read_only: spec.read_only,
        dynamic_typing: false,
        floating_point_range,
        integer_range,
    }
}

/// The names (and their prefixes) that `list_parameters` returns for `prefixes` and `depth`,
/// as rclcpp lists them: a name matches a prefix equal to it or followed by `.`; with a depth
/// `d > 0`, only names with fewer than `d` separators (counted from the end of the prefix, so
/// the one right after it counts) are listed, and without prefixes only names with fewer than
/// `d` separators in all.
pub fn list(params: &Params, prefixes: &[String], depth: u64) -> rcl::ListParametersResult {
    let separators = |s: &str| s.matches('.').count() as u64;
    let mut names = Vec::new();
    let mut name_prefixes: Vec<String> = Vec::new();
    for spec in params.specs() {
        let name = &spec.name;
        let listed = if prefixes.is_empty() {
            depth == DEPTH_RECURSIVE || separators(name) < depth
        } else {
            prefixes.iter().any(|p| {
                if name == p {
                    return true;
                }
                if !name.starts_with(&format!("{p}.")) {
                    return false;
                }
                depth == DEPTH_RECURSIVE || separators(&name[p.len()..]) < depth
            })
        };
        if !listed {
            continue;
        }
        names.push(name.clone());
        if let Some((prefix, _)) = name.rsplit_once('.')
            && !name_prefixes.iter().any(|p| p == prefix)
        {
            name_prefixes.push(prefix.to_string());
        }
    }
    rcl::ListParametersResult { names, prefixes: name_prefixes }
}

/// Checks one requested change against the declarations, without applying it.
fn check_change(params: &Params, parameter: &raw::Parameter) -> std::result::Result<(String, ParamValue), String> {
    let name = parameter.name.clone();
    let spec = params.specs().iter().find(|s| s.name == name).ok_or_else(|| format!("no parameter '{name}' on this node"))?;
    let value = ParamValue::from_ros(&ros2_client::ParameterValue::from(parameter.value.clone()))
        .ok_or_else(|| format!("'{name}' cannot be unset or take a byte array"))?;
    if spec.read_only {
        return Err(format!("parameter '{name}' is read-only while the node runs; restart the node to change it"));
    }
    spec.check(&value).map_err(|reason| format!("parameter '{name}': {reason} (allowed: {})", spec.allowed()))?;
    Ok((name, value))
}

fn outcome(result: std::result::Result<(), String>) -> raw::SetParametersResult {
    match result {
        Ok(()) => raw::SetParametersResult { successful: true, reason: String::new() },
        Err(reason) => raw::SetParametersResult { successful: false, reason },
    }
}

struct Servers {
    list: Server<rcl::ListParametersRequest, rcl::ListParametersResponse>,
    get: Server<rcl::GetParametersRequest, rcl::GetParametersResponse>,
    types: Server<rcl::GetParameterTypesRequest, rcl::GetParameterTypesResponse>,
    set: Server<rcl::SetParametersRequest, rcl::SetParametersResponse>,
    set_atomically: Server<rcl::SetParametersRequest, rcl::SetParametersAtomicallyResponse>,
    describe: Server<rcl::DescribeParametersRequest, rcl::DescribeParametersResponse>,
}

fn server<Q: ros2_client::Message + Clone + 'static, A: ros2_client::Message + 'static>(
    node: &mut Node,
    fqn: &str,
    service: &str,
    type_name: &str,
) -> Result<Server<Q, A>> {
    let name = Name::new(fqn, service).map_err(|e| Error::Name(format!("{fqn}/{service}: {e:?}")))?;
    node.create_server(
        ServiceMapping::Enhanced,
        &name,
        &ServiceTypeName::new("rcl_interfaces", type_name),
        crate::qos::ros_default(),
        crate::qos::ros_default(),
    )
    .map_err(|e| Error::Dds(format!("cannot serve {fqn}/{service}: {e:?}")))
}

/// Stops the services' task when dropped (the [`crate::RosNode`] holds it).
#[derive(Debug)]
pub(crate) struct ServicesGuard(Option<tokio::sync::oneshot::Sender<()>>);

impl Drop for ServicesGuard {
    fn drop(&mut self) {
        if let Some(stop) = self.0.take() {
            let _ = stop.send(());
        }
    }
}

/// Creates the six services under the node's fully qualified name and answers them on the
/// current tokio runtime until the returned guard is dropped.
pub(crate) fn serve(
    node: &mut Node,
    context: &ros2_client::Context,
    fqn: &str,
    params: Params,
    clock: crate::NodeClock,
) -> Result<ServicesGuard> {
    let (stop_tx, mut stop) = tokio::sync::oneshot::channel::<()>();
    let servers = Servers {
        list: server(node, fqn, "list_parameters", "ListParameters")?,
        get: server(node, fqn, "get_parameters", "GetParameters")?,
        types: server(node, fqn, "get_parameter_types", "GetParameterTypes")?,
        set: server(node, fqn, "set_parameters", "SetParameters")?,
        set_atomically: server(node, fqn, "set_parameters_atomically", "SetParametersAtomically")?,
        describe: server(node, fqn, "describe_parameters", "DescribeParameters")?,
    };
    let events = node
        .create_publisher::<raw::ParameterEvent>(&context.get_parameter_events_topic(), None)
        .map_err(|e| Error::Dds(format!("cannot publish /parameter_events: {e:?}")))?;
    let fqn = fqn.to_string();
    tokio::spawn(async move {
        let publish_changes = |changed: Vec<(String, ParamValue)>| {
            if changed.is_empty() {
                return;
            }
            let event = raw::ParameterEvent {
                stamp: ros2_client::builtin_interfaces::Time::from_nanos(crate::clock::nanos_from_time(&clock.now())),
                node: fqn.clone(),
                new_parameters: Vec::new(),
                changed_parameters: changed
                    .iter()
                    .map(|(name, value)| raw::Parameter { name: name.clone(), value: raw_value(value) })
                    .collect(),
                deleted_parameters: Vec::new(),
            };
            if let Err(e) = events.publish(event) {
                log::warn!("parameter event not sent: {e:?}");
            }
        };
        let s = &servers;
        let mut list = Box::pin(s.list.receive_request_stream());
        let mut get = Box::pin(s.get.receive_request_stream());
        let mut types = Box::pin(s.types.receive_request_stream());
        let mut set = Box::pin(s.set.receive_request_stream());
        let mut set_atomically = Box::pin(s.set_atomically.receive_request_stream());
        let mut describe = Box::pin(s.describe.receive_request_stream());
        let value_of = |name: &str| -> raw::ParameterValue {
            match params.specs().iter().any(|s| s.name == name) {
                true => raw_value(&params.get(name)),
                false => raw::ParameterValue::from(ros2_client::ParameterValue::NotSet),
            }
        };
        loop {
            let sent = tokio::select! {
                _ = &mut stop => break,
                Some(Ok((id, req))) = list.next() => {
                    let result = list_result(&params, &req);
                    s.list.async_send_response(id, rcl::ListParametersResponse { result }).await.map_err(|e| format!("{e:?}"))
                }
                Some(Ok((id, req))) = get.next() => {
                    let values = req.names.iter().map(|n| value_of(n)).collect();
                    s.get.async_send_response(id, rcl::GetParametersResponse { values }).await.map_err(|e| format!("{e:?}"))
                }
                Some(Ok((id, req))) = types.next() => {
                    let values = req.names.iter().map(|n| value_of(n).ptype).collect();
                    s.types.async_send_response(id, rcl::GetParameterTypesResponse { values }).await.map_err(|e| format!("{e:?}"))
                }
                Some(Ok((id, req))) = set.next() => {
                    let mut changed = Vec::new();
                    let results = req.parameter.iter().map(|p| {
                        let result = check_change(&params, p).and_then(|(name, value)| {
                            params.try_set(&name, value.clone())?;
                            changed.push((name, value));
                            Ok(())
                        });
                        if let Err(reason) = &result {
                            log::warn!("refused to set '{}': {reason}", p.name);
                        }
                        outcome(result)
                    }).collect();
                    for (name, value) in &changed {
                        log::info!("parameter '{name}' set to {value}");
                    }
                    publish_changes(changed);
                    s.set.async_send_response(id, rcl::SetParametersResponse { results }).await.map_err(|e| format!("{e:?}"))
                }
                Some(Ok((id, req))) = set_atomically.next() => {
                    let checked: std::result::Result<Vec<_>, String> = req.parameter.iter().map(|p| check_change(&params, p)).collect();
                    let result = checked.and_then(|changes| params.try_set_all(&changes).map(|()| changes));
                    let result = match result {
                        Ok(changes) => { publish_changes(changes); Ok(()) }
                        Err(reason) => Err(reason),
                    };
                    s.set_atomically.async_send_response(id, rcl::SetParametersAtomicallyResponse { result: outcome(result) }).await.map_err(|e| format!("{e:?}"))
                }
                Some(Ok((id, req))) = describe.next() => {
                    let values = req.names.iter().map(|n| match params.specs().iter().find(|s| &s.name == n) {
                        Some(spec) => descriptor(spec),
                        None => raw::ParameterDescriptor {
                            name: n.clone(), r#type: 0, description: format!("no parameter '{n}' on this node"),
                            additional_constraints: String::new(), read_only: true, dynamic_typing: false,
                            floating_point_range: Vec::new(), integer_range: Vec::new(),
                        },
                    }).collect();
                    s.describe.async_send_response(id, rcl::DescribeParametersResponse { values }).await.map_err(|e| format!("{e:?}"))
                }
                else => break,
            };
            if let Err(e) = sent {
                log::warn!("parameter service response not sent: {e}");
            }
        }
    });
    Ok(ServicesGuard(Some(stop_tx)))
}

fn list_result(params: &Params, req: &rcl::ListParametersRequest) -> rcl::ListParametersResult {
    list(params, &req.prefixes, req.depth)
}
