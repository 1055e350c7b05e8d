//! What every ROS 2 node shares: DDS context, QoS profiles, parameters, naming and remapping
