# Parameters of the space_id nodes (ros__parameters), loaded with
#   --ros-args --params-file config/nodes.yaml
# by `space-id demo` and launch/space_id.launch.py. Each value here is also the node's
# declared default; `scenario` is usually overridden on the command line. Keys are
# `/**/node_name`, so the file reaches the nodes under any namespace.
/**/sim:
  ros__parameters:
    use_sim_time: false      # the sim owns time: it publishes /clock
    scenario: paper_cube     # path, or a name under config/scenarios
    mode: lockstep           # lockstep | realtime
    command_timeout: 1.0     # wall s to wait for the commands of a step (lockstep)
    hold_timeout: 0.25       # simulated s a held command is kept before the safe state
    start_delay: 0.5         # wall s between discovering the graph and step 0
    wait_for_subscribers: 1  # readers of every measurement topic before step 0
    start_timeout: 60.0      # wall s for the graph, then for the first command; 0: forever
    wait_for_all_readers: 0  # readers of /clock, sim/contact, sim/markers too (a recorder)
    marker_period: 0.1       # simulated s; 0: no markers
    diagnostics_period: 1.0  # simulated s
    brake_damping: 2000.0    # N m s/rad, arm joint brakes in the safe state
    exit_when_done: true
    max_penetration: 0.01    # m; a deeper contact stops the run as diverged
    reader_lead: 1.0         # lockstep: simulated s ahead of its readers' acknowledgement; 0: off
    realtime_priority: 0     # SCHED_FIFO 1-99 for its threads; 0: normal scheduling

/**/contact_controller:
  ros__parameters:
    use_sim_time: true
    scenario: paper_cube     # its controller section gives the gains
    diagnostics_period: 1.0
    wait_for_command_readers: 1  # sim (2 with a recorder) before the first command
    start_timeout: 60.0
    identification_period: 1.0   # simulated s between the estimator's reports (its
                                 # publish_period); release_when_identified waits for each
    identification_timeout: 5.0  # wall s a measurement waits for a report; 0: no wait
    world_frame: world       # the frames of the measurements, as for the estimator
    base_frame: base_link
    target_frame: target
    realtime_priority: 0     # SCHED_FIFO 1-99 for its threads; 0: normal scheduling
    autostart: true          # to active by itself; false: the lifecycle transitions are driven

/**/estimator:
  ros__parameters:
    use_sim_time: true
    rows: all
    sources: [base_wrench, joint_effort]  # both, fused; or either alone
    navigation: target_odom  # target/odom (pose + twist) | target_pose (target/pose, pose only)
    model: auto              # momentum | motion | auto: motion for target_pose
    window: 10.0             # s re-weighted (momentum) or refitted (motion) before folded
    noise: nominal           # preset whose sensor sigmas are assumed
    wrench_sigma: [-1.0]     # [force N, torque N m] per sample; [-1.0]: the preset's
    effort_sigma: [-1.0]     # one joint-effort sigma per joint, N m; [-1.0]: the preset's
    state_sigma: [-1.0]      # base position (3), twist (6), joint rates; [-1.0]: the preset's
    control_dt: 0.005
    accuracy: [0.0]          # 3 sigma asked for [mass rel, CoM m, inertia rel]; [0.0]: none
    block: 0.5
    publish_period: 1.0
    final_after: 1.0         # wall s without a measurement: the stream's final estimate
    diagnostics_period: 1.0  # wall s between diagnostics (and with each estimate)
    world_frame: world       # the odometries' header frame (a stack's own: map, ...)
    base_frame: base_link    # the base odometry's child frame, the base wrench's frame
    target_frame: target     # the navigation's child frame
    state_file: ''           # snapshot loaded at start, written at shutdown; '': none
    autostart: true          # to active by itself; false: the lifecycle transitions are driven

/**/bag_recorder:
  ros__parameters:
    use_sim_time: true
    output: ''               # empty: bags/<timestamp>
    storage: mcap            # mcap | sqlite3
    diagnostics_period: 1.0

/**/bag_player:
  ros__parameters:
    use_sim_time: false
    bag: ''
    rate: 1.0                # 0: as fast as possible
    topics: ['']             # empty: all but /diagnostics and the commands
    wait_for_subscribers: 1
    start_delay: 0.5
    start_timeout: 60.0
