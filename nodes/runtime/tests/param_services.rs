//! The node's own parameter services over DDS, called with ros2-client's service clients as a
//! `ros2 param` tool calls them: list, get, types, describe (description, range, allowed values,
//! read-only flag as declared), set (dynamic parameters change live, the rest are refused with
//! the reason) and set atomically (all or nothing), with the change on `/parameter_events`.

use futures::StreamExt as _;
use lfgp_runtime::{DdsConfig, DiscoveryRange, NodeSpec, ParamSpec, ParamValue, RosArgs, RosNode};
use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces as rcl;
use ros2_client::{Name, ServiceMapping, ServiceTypeName};
use std::time::Duration;

async fn call<Q: ros2_client::Message + Clone + 'static, A: ros2_client::Message + 'static>(
    node: &mut ros2_client::Node,
    service: &str,
    type_name: &str,
    request: Q,
) -> A {
    let qos = lfgp_runtime::qos::ros_default();
    let client = node
        .create_client::<Q, A>(
            ServiceMapping::Enhanced,
            &Name::new("/lfgp/tuned", service).unwrap(),
            &ServiceTypeName::new("rcl_interfaces", type_name),
            qos.clone(),
            qos,
        )
        .unwrap();
    assert!(lfgp_runtime::wait_for_service(&client, node, Duration::from_secs(20)).await, "{service} was not discovered within 20 s");
    // On a loaded machine a request sent the moment the service is seen can still be lost
    // while the reply path is being matched (the tool's own clients resend the same way); an
    // answer later than 10 s is never waited for, so nothing is applied twice.
    for _ in 0..3 {
        if let Ok(answer) = tokio::time::timeout(Duration::from_secs(10), client.async_call_service(request.clone())).await {
            return answer.unwrap();
        }
    }
    panic!("{service} did not answer three requests within 10 s each")
}

fn double(v: f64) -> raw::ParameterValue {
    raw::ParameterValue::from(ros2_client::ParameterValue::Double(v))
}

#[tokio::test(flavor = "current_thread")]
async fn parameters_are_listed_described_and_set_as_declared() {
    let domain_id = lfgp_test_support::domain();
    let config = DdsConfig { domain_id, range: DiscoveryRange::Localhost };
    let context = config.context().unwrap();
    let specs = vec![
        ParamSpec::double("gain", 1.0, "controller gain").range(0.0, 2.0).dynamic(),
        ParamSpec::int("seed", 7, "seed of the first episode").range(0.0, 100.0),
        ParamSpec::string("mode", "lockstep", "how to step").choices(&["lockstep", "realtime"]),
        ParamSpec::double("filter.cutoff_hz", 5.0, "low-pass cutoff").dynamic(),
    ];
    let (_, args) = RosArgs::split(["--ros-args", "-p", "seed:=9"]).unwrap();
    let served = RosNode::start(&context, NodeSpec::new("tuned", specs), args).unwrap();
    let params = served.params().clone();

    let caller_context = config.context().unwrap();
    let mut caller = caller_context.new_node(ros2_client::NodeName::new("/", "caller").unwrap(), ros2_client::NodeOptions::new()).unwrap();
    let spinner = caller.spinner().unwrap();
    tokio::spawn(spinner.spin());
    let events = caller.create_subscription::<raw::ParameterEvent>(&caller_context.get_parameter_events_topic(), None).unwrap();
    let mut events = Box::pin(events.async_stream());

    let listed: rcl::ListParametersResponse =
        call(&mut caller, "list_parameters", "ListParameters", rcl::ListParametersRequest { prefixes: vec![], depth: 0 }).await;
    assert_eq!(listed.result.names, ["gain", "seed", "mode", "filter.cutoff_hz", "use_sim_time"]);
    assert_eq!(listed.result.prefixes, ["filter"]);
    let top: rcl::ListParametersResponse =
        call(&mut caller, "list_parameters", "ListParameters", rcl::ListParametersRequest { prefixes: vec![], depth: 1 }).await;
    assert!(!top.result.names.contains(&"filter.cutoff_hz".to_string()), "{:?}", top.result.names);
    // rclcpp counts the separator right after a prefix: depth 1 under `filter` lists nothing below it.
    for (depth, listed) in [(1, false), (2, true), (0, true)] {
        let under: rcl::ListParametersResponse =
            call(&mut caller, "list_parameters", "ListParameters", rcl::ListParametersRequest { prefixes: vec!["filter".into()], depth })
                .await;
        assert_eq!(under.result.names.contains(&"filter.cutoff_hz".to_string()), listed, "depth {depth}: {:?}", under.result.names);
    }

    let got: rcl::GetParametersResponse =
        call(&mut caller, "get_parameters", "GetParameters", rcl::GetParametersRequest { names: vec!["seed".into(), "nothing".into()] })
            .await;
    assert_eq!((got.values[0].ptype, got.values[0].int_value), (2, 9), "the -p override");
    assert_eq!(got.values[1].ptype, 0, "an unknown name is NOT_SET");
    let types: rcl::GetParameterTypesResponse = call(
        &mut caller,
        "get_parameter_types",
        "GetParameterTypes",
        rcl::GetParameterTypesRequest { names: vec!["gain".into(), "mode".into()] },
    )
    .await;
    assert_eq!(types.values, [3, 4]);

    let described: rcl::DescribeParametersResponse = call(
        &mut caller,
        "describe_parameters",
        "DescribeParameters",
        rcl::DescribeParametersRequest { names: vec!["gain".into(), "seed".into(), "mode".into()] },
    )
    .await;
    let [gain, seed, mode] = &described.values[..] else { panic!("{:?}", described.values) };
    assert_eq!((gain.description.as_str(), gain.read_only, gain.r#type), ("controller gain", false, 3));
    assert_eq!((gain.floating_point_range[0].from_value, gain.floating_point_range[0].to_value), (0.0, 2.0));
    assert!(gain.integer_range.is_empty());
    assert!(seed.read_only && seed.integer_range[0].from_value == 0 && seed.integer_range[0].to_value == 100, "{seed:?}");
    assert!(mode.additional_constraints.contains("one of 'lockstep', 'realtime'"), "{mode:?}");

    let set: rcl::SetParametersResponse = call(
        &mut caller,
        "set_parameters",
        "SetParameters",
        rcl::SetParametersRequest {
            parameter: vec![
                raw::Parameter { name: "gain".into(), value: double(1.5) },
                raw::Parameter { name: "seed".into(), value: raw::ParameterValue::from(ros2_client::ParameterValue::Integer(3)) },
                raw::Parameter { name: "gain".into(), value: double(9.0) },
            ],
        },
    )
    .await;
    assert!(set.results[0].successful, "{:?}", set.results[0]);
    assert!(!set.results[1].successful && set.results[1].reason.contains("read-only"), "{:?}", set.results[1]);
    assert!(!set.results[2].successful && set.results[2].reason.contains("out of range [0, 2]"), "{:?}", set.results[2]);
    assert_eq!(params.get("gain"), ParamValue::Double(1.5), "the node sees the change");
    assert_eq!(params.get("seed"), ParamValue::Int(9));
    assert_eq!(params.changes(), 1);

    let event = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            let (event, _) = events.next().await.unwrap().unwrap();
            if event.node == "/lfgp/tuned" {
                return event;
            }
        }
    })
    .await
    .expect("no parameter event for the change");
    assert_eq!(event.changed_parameters.len(), 1);
    assert_eq!((event.changed_parameters[0].name.as_str(), event.changed_parameters[0].value.double_value), ("gain", 1.5));

    let atomic: rcl::SetParametersAtomicallyResponse = call(
        &mut caller,
        "set_parameters_atomically",
        "SetParametersAtomically",
        rcl::SetParametersRequest {
            parameter: vec![
                raw::Parameter { name: "filter.cutoff_hz".into(), value: double(2.0) },
                raw::Parameter {
                    name: "mode".into(),
                    value: raw::ParameterValue::from(ros2_client::ParameterValue::String("realtime".into())),
                },
            ],
        },
    )
    .await;
    assert!(!atomic.result.successful && atomic.result.reason.contains("'mode' is read-only"), "{:?}", atomic.result);
    assert_eq!(params.get("filter.cutoff_hz"), ParamValue::Double(5.0), "all or nothing");
}
