version: 9
storage_identifier: mcap
duration:
  nanoseconds: 9950000000
starting_time:
  nanoseconds_since_epoch: 1700000000000000000
message_count: 15
topics_with_message_count:
- topic_metadata:
    name: /lfgp/observation
    type: lfgp_msgs/msg/Observation
    serialization_format: cdr
    offered_qos_profiles:
    - history: keep_last
      depth: 100
      reliability: reliable
      durability: volatile
      deadline:
        sec: 9223372036
        nsec: 854775807
      lifespan:
        sec: 9223372036
        nsec: 854775807
      liveliness: automatic
      liveliness_lease_duration:
        sec: 9223372036
        nsec: 854775807
      avoid_ros_namespace_conventions: false
    type_description_hash: RIHS01_0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef
  message_count: 10
- topic_metadata:
    name: /lfgp/intention
    type: lfgp_msgs/msg/Intention
    serialization_format: cdr
    offered_qos_profiles:
    - history: keep_last
      depth: 1
      reliability: reliable
      durability: transient_local
      deadline:
        sec: 9223372036
        nsec: 854775807
      lifespan:
        sec: 9223372036
        nsec: 854775807
      liveliness: automatic
      liveliness_lease_duration:
        sec: 9223372036
        nsec: 854775807
      avoid_ros_namespace_conventions: false
    type_description_hash: ''
  message_count: 11
compression_format: ''
compression_mode: ''
relative_file_paths:
- demo_0.mcap
- demo_1.mcap
files:
- path: demo_0.mcap
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  duration:
    nanoseconds: 4950000000
  message_count: 7
- path: demo_1.mcap
  starting_time:
    nanoseconds_since_epoch: 1700000005000000000
  duration:
    nanoseconds: 4950000000
  message_count: 8
custom_data:
  lfgp.main_task: stack
  lfgp.protocol: reference
ros_distro: jazzy
