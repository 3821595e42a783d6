rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 59997000000
  files:
  - duration:
      nanoseconds: 59997000000
    message_count: 51429
    path: broad_sample.mcap
    starting_time:
      nanoseconds_since_epoch: 1700000020002500000
  message_count: 51429
  relative_file_paths:
  - broad_sample.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1700000020002500000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 17143
    topic_metadata:
      name: /imu/data_raw
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 17143
    topic_metadata:
      name: /imu/mag
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/MagneticField
      type_description_hash: 
        RIHS01_e80f32f56a20486c9923008fc1a1db07bbb273cbbf6a5b3bfa00835ee00e4dff
  - message_count: 17143
    topic_metadata:
      name: /ground_truth/orientation
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/QuaternionStamped
      type_description_hash: 
        RIHS01_381add86c6c3160644d228ca342182c7fd6c7fab11c7a85ad817a9cc22dbac6e
  version: 9
