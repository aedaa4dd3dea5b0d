# Parameters of the paci_watchdog node.
# Generated from paci_watchdog/core/settings.py by `python -m paci_watchdog.core.settings --write`:
# edit the schema there, not this file. The wildcard key applies in any namespace
# (a bare node-name key would be ignored once the node runs in a namespace).
/**/paci_watchdog:
  ros__parameters:
    # ---- robot
    # example-robot-data robot used until a robot_description arrives -- read-only
    robot_model: ur5
    # URDF file to load instead of robot_model (empty: use robot_model) -- read-only
    urdf_path: ""
    # model joints the plan does not move, with fixed_joint_values (__none__: none) -- rebuilds the sweep
    fixed_joint_names: ["__none__"]
    # values of fixed_joint_names (rad or m) -- rebuilds the sweep
    fixed_joint_values: [0.0]
    # frame of plans and obstacles (empty: the URDF's root link, world for the UR5)
    planning_frame: ""
    # ---- method
    # collision method (conservative never misses; paper is the published one) -- one of conservative, paper; rebuilds the sweep
    method: conservative
    # ---- paper method
    # paper method: poses along the plan -- [2, 10000]; rebuilds the sweep
    resolution: 15
    # paper method: Coons patch mesh [m, n] -- 2 values, each in [2, 1000]; rebuilds the sweep
    mesh: [8, 8]
    # paper method: grid spacing (m) -- [0.0001, 10.0]; rebuilds the sweep
    grid: 0.02
    # paper method: time step (s) -- [0.0001, 10.0]; rebuilds the sweep
    time_step: 0.05
    # paper method: arm width (m) -- [0.0, 2.0]; rebuilds the sweep
    arm_width: 0.12
    # ---- conservative method
    # conservative: distance added around the robot (m) -- [0.0, 5.0]; rebuilds the sweep
    safety_margin: 0.0
    # conservative: revolute joint position uncertainty, turned into a Cartesian inflation per link (rad) -- [0.0, 1.0]; rebuilds the sweep
    joint_uncertainty: 0.0
    # conservative: prismatic joint position uncertainty, turned into a Cartesian inflation per link (m) -- [0.0, 1.0]; rebuilds the sweep
    prismatic_uncertainty: 0.0
    # conservative: bound on motion within one slab (sets the resolution) (m) -- [0.0001, 1.0]; rebuilds the sweep
    interpolation_tolerance: 0.015
    # conservative: longest slab (s) -- [0.0001, 10.0]; rebuilds the sweep
    max_slab_duration: 0.02
    # conservative: refuse (fail safe) plans needing more slabs than this: bounded build time -- [1, 100000000]; rebuilds the sweep
    max_slabs: 200000
    # ---- obstacles
    # growth of every obstacle semi-axis per second from the first predicted step (m/s) -- [0.0, 10.0]
    uncertainty_growth_rate: 0.05
    # predictions older than this fail safe (s) -- [0.001, 3600.0]
    prediction_timeout: 1.0
    # an obstacle whose first step lies further ahead than this fails safe (a predictor clock ahead of the watchdog's: a live predictor's first step is the present, set its latency here) (s) -- [0.0, 86400.0]
    max_prediction_lead: 2.0
    # until the first obstacle snapshot arrives, fail safe (ERROR 'no predictions yet', the plan flagged); false accepts an empty world
    require_predictions: true
    # take obstacle orientation from the markers (x axis = depth)
    use_marker_orientation: false
    # extra nav_msgs/Path topics, one obstacle each (__none__: none) -- read-only
    path_topics: ["__none__"]
    # width, height, depth per path topic, flattened (positive, 3 per topic) (m) -- each in [0.0, 100.0]; read-only
    path_sizes: [0.0]
    # ---- plan following
    # the slowest fraction of planned speed the controller may run at -- [0.01, 1.0]
    min_speed_scale: 0.5
    # how early or late the robot may be relative to its measured progress (s) -- [0.0, 5.0]
    timing_tolerance: 0.1
    # per joint: farther than this from every pose the robot can have reached = not following the plan (rad or m) -- [0.0001, 3.2]
    tracking_tolerance: 0.1
    # joint states older than this count as missing (s) -- [0.01, 60.0]
    joint_states_timeout: 0.5
    # speed advice and speed_scaling: how long the robot may keep its current rate after a new speed scale is sent or applied before it runs at it (the switching logic's, relay's and controller's reaction) (s) -- [0.0, 10.0]
    speed_change_time: 0.2
    # fail safe without recent joint states; false judges by the clock alone
    require_joint_states: false
    # ---- outputs
    # re-check rate without new input: time to collision counts down, and an input that stopped fails safe at the first re-check after its timeout (Hz) -- [0.1, 1000.0]
    check_rate: 20.0
    # publish RViz markers on ~/markers
    publish_markers: true
    # minimum time between marker messages (s) -- [0.0, 3600.0]
    markers_period: 0.5
    # speed advice: the speed scales the plan is judged at, strictly decreasing (1: as planned, 0: stop); the advice is the largest whose run is clear, -1 when none is -- each in [0.0, 1.0], strictly decreasing
    speed_scale_ladder: [1.0, 0.75, 0.5, 0.25, 0.0]
    # publish ~/safe_speed_scale (and its diagnostics key) on every check: the largest speed_scale_ladder value whose run stays clear; a check that flags something then costs more than a check (the ladder judged: about 2x offline, about 3x per obstacle in the node with the progress moving), so it is off unless a switching logic reads it
    speed_advice: false
