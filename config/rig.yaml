# Parameters of the emulated rig and its node graph (ROS 2 parameter file; also
# `gear-whine simulate --config`). Use it with one of controller_{none,A,B,C}.yaml:
#   ros2 run gear_whine_ros plant_node --ros-args --params-file rig.yaml --params-file controller_B.yaml
# Every rig parameter, its unit, range and source: `gear-whine params` or the README.
# The values below are the defaults at the paper's operating point; edit a copy to change them.
# The rig's parameters are shared by every node (the plant integrates them, the PID takes
# its set point and feed-forward start from them, the FxLMS its period and mesh orders),
# hence the wildcard section. A node's own section is '/**/plant_node': the node of that
# name in any namespace (rcl gives a section 'plant_node' to /plant_node only), so
# `-r __ns:=/rig1` (gear-whine rig --namespace /rig1) keeps every value.
/**:
  ros__parameters:
    use_sim_time: true         # every node follows the plant's /clock
    load_torque: 20.0          # M_L [N m], paper Section 4
    mesh_frequency: 200.0      # target mesh frequency [Hz], paper Section 4
    sensor_rate: 10000.0       # sensor and control rate [Hz]
    time_step: 1.1111111111111112e-05  # internal RK4 step [s], 1/90000: nine per 10 kHz sample; the paper used 1.0e-6
    friction: xu               # Xu et al. 2007 EHL friction, or none
    start: feedforward         # rest | feedforward
    transport: blocks          # blocks (real time at 10 kHz) | samples (the paper's timing)
    block_size: 20             # samples per block: the PID and the FxLMS answer once per block
/**/plant_node:
  ros__parameters:
    mode: lockstep             # lockstep | realtime
    duration: 0.0              # [s] simulated, then the plant stops (0: until stopped)
    recorder: true             # wait for recorder_node at start and never outrun it
    command_timeout: 5.0       # [s] wall: lockstep wait for a tick's commands (> DDS repair, 3 s)
    startup_timeout: 30.0      # [s] wall: wait for the other nodes to appear
    clock_rate: 100.0          # [Hz] /clock messages per simulated second
    recorder_window: 500       # [ticks] lockstep lead over the recorder, at most
    ripple_fade: 0.01          # [s] a dropped or stale ripple fades to zero over this
    command_max_age: 0.05      # [s] realtime: older commands are stale
    stats_period: 1.0          # [s] realtime: /rig/timing period
    monitor_rate: 100.0        # [Hz] blocks: per-sample topics for ROS tools (the bag has all)
/**/pid_node:
  ros__parameters:
    kp: 2.5                    # [N m s/rad]
    ki: 60.0                   # [N m/rad]
    kd: 0.0                    # [N m s^2/rad]
    output_min: -100.0         # [N m]
    output_max: 100.0          # [N m]
    speed_filter_hz: 50.0      # low-pass of the measured speed [Hz]
/**/recorder_node:
  ros__parameters:
    output: ""                 # bag directory to create: set it (-p output:=DIR)
