# A plausible instrumented rig: the paper's ideal sensors and secondary path replaced by
# what a test bench has. Use after the shipped files, for the graph or the offline runner:
#   gear-whine rig --controller B --duration 2 --out runs/real --params config/realistic.yaml
#   gear-whine simulate --controller B --duration 2 --config config/realistic.yaml
# Every value: its unit and the class of device or the reference it stands for
# (gear_whine_ros/physics/sensors.py and inverter.py document each parameter).
# The secondary path changes with the inverter: identify the tables on this rig first,
#   gear-whine identify --config config/realistic.yaml --error all --out DIR
# and run with --secondary-path DIR/secondary_path_harmonic_<signal>.csv.
/**/plant_node:
  ros__parameters:
    # Encoders: a sin/cos encoder of 2048 lines interpolated to 20 bits per revolution
    # (Heidenhain ERN 1387 / ECN 1313 class), its interpolation error about 1 % of a
    # signal period: 0.01 * 2 pi / 2048 rad.
    encoder_counts: 1048576            # [counts/rev] 2^20
    encoder_lines: 2048                # [lines/rev]
    encoder_interpolation_error: 3.07e-05  # [rad]
    # The angular accelerations from angular accelerometers (a pair of linear IEPE
    # accelerometers on the shaft's rim), not from the encoder's counts twice
    # differentiated: the usual choice on a gear-whine rig.
    angular_acceleration_source: accelerometer
    angular_accelerometer_noise_density: 3.0e-03  # [rad/s^2/sqrt(Hz)] two of 2e-4 m/s^2/sqrt(Hz), 0.1 m apart: sqrt(2) 2e-4 / 0.1
    angular_accelerometer_sensitivity_error: 0.02  # [-] after calibration
    angular_accelerometer_range: 1.0e+04  # [rad/s^2] full scale of its channel
    # Bearing accelerometers: IEPE, 100 mV/g, spectral noise 50 ug/sqrt(Hz) at the mesh
    # orders (general-purpose ICP class), calibrated to 2 %, into a +-5 V input (+-50 g).
    accelerometer_noise_density: 5.0e-04  # [m/s^2/sqrt(Hz)]
    accelerometer_sensitivity_error: 0.02  # [-]
    accelerometer_range: 490.0          # [m/s^2] 50 g
    adc_bits: 24                        # [bits] a vibration DAQ's delta-sigma ADC
    noise_seed: 1
    # The drive: a traction inverter switching at 10 kHz. Its current loop closes at
    # 1.5 kHz (first order, IMC-tuned PI: Harnefors & Nee 1998), computation and PWM
    # delay 1.5 switching periods (Bae & Sul 2003), the rig motor's peak torque 100 N m
    # (the steady torque is 29 N m), a 16-bit torque reference over +-327 N m.
    current_loop_bandwidth: 1500.0      # [Hz]
    inverter_delay: 1.5e-04             # [s] rounded to 13 physics steps of 11.1 us: 144 us
    torque_limit: 100.0                 # [N m]
    torque_resolution: 0.01             # [N m]
/**/fxlms_node:
  ros__parameters:
    # The model of the secondary path 10 % in gain and 10 deg in phase off at every
    # order (a table identified at another operating point or temperature; chosen,
    # within the 90 deg the FxLMS tolerates).
    path_gain_error: 1.1
    path_phase_error: 10.0
