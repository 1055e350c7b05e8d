rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 902355492
  starting_time:
    nanoseconds_since_epoch: 1798125137314614075
  message_count: 1544
  topics_with_message_count:
    - topic_metadata:
        name: "/object/state"
        type: "softmanip_msgs/msg/ObjectState"
        serialization_format: "cdr"
        offered_qos_profiles:
          - history: keep_last
            depth: 10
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
        type_description_hash: ""
      message_count: 258
    - topic_metadata:
        name: "/reward/intrinsic"
        type: "softmanip_msgs/msg/IntrinsicReward"
        serialization_format: "cdr"
        offered_qos_profiles:
          - history: keep_last
            depth: 10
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
        type_description_hash: ""
      message_count: 256
    - topic_metadata:
        name: "/robot/command"
        type: "softmanip_msgs/msg/ActuatorCommand"
        serialization_format: "cdr"
        offered_qos_profiles:
          - history: keep_last
            depth: 10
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
        type_description_hash: ""
      message_count: 257
    - topic_metadata:
        name: "/robot/markers"
        type: "visualization_msgs/msg/MarkerArray"
        serialization_format: "cdr"
        offered_qos_profiles:
          - history: keep_last
            depth: 10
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
        type_description_hash: ""
      message_count: 259
    - topic_metadata:
        name: "/robot/state"
        type: "softmanip_msgs/msg/RobotState"
        serialization_format: "cdr"
        offered_qos_profiles:
          - history: keep_last
            depth: 10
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
        type_description_hash: ""
      message_count: 258
    - topic_metadata:
        name: "/step/outcome"
        type: "softmanip_msgs/msg/StepOutcome"
        serialization_format: "cdr"
        offered_qos_profiles:
          - history: keep_last
            depth: 10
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
        type_description_hash: ""
      message_count: 256
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - "example_pusher_0.mcap"
  files:
    - path: "example_pusher_0.mcap"
      starting_time:
        nanoseconds_since_epoch: 1798125137314614075
      duration:
        nanoseconds: 902355492
      message_count: 1544
  custom_data: ~
  ros_distro: jazzy
