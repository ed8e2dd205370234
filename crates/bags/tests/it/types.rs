//! The type table `check` decodes with covers every compiled-in definition, and the schema
//! comparison notices a stored definition that differs from the compiled one.

use lfgp_bags::types::{decode, known_types, schema_matches};
use lfgp_msgs::RosMessage;
use lfgp_msgs::msg::Observation;

#[test]
fn every_registry_type_has_a_decoder() {
    let known: Vec<&str> = known_types().collect();
    for name in lfgp_msgs::registry::type_names() {
        assert!(known.contains(&name), "{name} is compiled into lfgp_msgs but check cannot decode it");
    }
    assert!(decode("lfgp_msgs/msg/Observation", &lfgp_msgs::cdr::to_bytes(&Observation::default()).unwrap()).unwrap().is_ok());
    assert!(decode("lfgp_msgs/Observation", &[0, 1, 0, 0, 1]).unwrap().is_err(), "a short payload must not decode");
    assert!(decode("nobody_msgs/msg/Nothing", &[0, 1, 0, 0]).is_none());
}

#[test]
fn stored_schemas_are_compared_field_by_field() {
    let ours = Observation::ros2msg_schema();
    assert_eq!(schema_matches(Observation::TYPE_NAME, &ours), Ok(Some(())));
    // Comments and blank lines do not matter.
    let stripped: String = ours.lines().map(|l| l.split('#').next().unwrap_or("").trim_end().to_string() + "\n").collect();
    assert_eq!(schema_matches(Observation::TYPE_NAME, &stripped), Ok(Some(())));
    let renamed = ours.replace("bool truncated", "bool done");
    assert!(schema_matches(Observation::TYPE_NAME, &renamed).unwrap_err().contains("done"));
    // A dependency that changed is found too.
    let dep = ours.replace("uint32 step", "uint64 step");
    assert!(schema_matches(Observation::TYPE_NAME, &dep).is_err());
    assert_eq!(schema_matches("nobody_msgs/msg/Nothing", "int32 x\n"), Ok(None));
}
