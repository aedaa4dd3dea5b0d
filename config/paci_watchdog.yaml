# Parameters of the paci_watchdog node. The wildcard key applies in any namespace
# (a bare node-name key would be ignored once the node runs in a namespace).
/**/paci_watchdog:
  ros__parameters:
    robot_model: ur5                 # until a robot_description arrives (read-only)
    urdf_path: ""                    # a URDF file instead of robot_model (read-only)
    method: conservative             # conservative (never misses) | paper (the published method)
    # paper method
    resolution: 15
    mesh: [8, 8]
    grid: 0.02
    time_step: 0.05
    arm_width: 0.12
    # conservative method
    safety_margin: 0.0               # m added around the robot
    joint_uncertainty: 0.0           # rad per joint, turned into a Cartesian inflation per link
    interpolation_tolerance: 0.02    # m: bound on motion inside one slab (sets the resolution)
    max_slab_duration: 0.02          # s
    max_slabs: 200000                # refuse larger plans rather than stall
    # obstacles
    uncertainty_growth_rate: 0.05    # m/s added to every semi-axis from the first predicted step
    prediction_timeout: 1.0          # s without predictions (after the first) -> fail safe
    max_prediction_lead: 60.0        # s: predictions starting further ahead are rejected
    planning_frame: ""               # empty: the URDF's root link (world for the UR5)
    use_marker_orientation: false
    fixed_joint_names: ["__none__"]  # e.g. [panda_finger_joint1, panda_finger_joint2]
    fixed_joint_values: [0.0]
    path_topics: ["__none__"]        # extra nav_msgs/Path topics, one obstacle each (read-only)
    path_sizes: [0.0]                # width, height, depth per path topic (read-only)
    # outputs
    check_rate: 20.0                 # Hz re-check without new input
    publish_markers: true
    markers_period: 0.5              # s between marker messages
