# Controller setup D, beyond the paper: FxLMS on the virtual sensor of the dynamic mesh force F_N,
# estimated from both bearings' LOA accelerations (control/mesh_force_estimator.py).
# Use after rig.yaml: --params-file rig.yaml --params-file controller_D.yaml
/**/plant_node:
  ros__parameters:
    fxlms: true                # wait for the FxLMS's command every block (tick with samples)
/**/fxlms_node:
  ros__parameters:
    error_signal: mesh_force_estimate
    harmonics: [1, 2, 3]       # mesh orders cancelled
    step_size: 20.0            # kappa [1/s]: per-order time constant 2 / kappa
    leakage: 0.0               # lambda [1/s]
    output_limit: 20.0         # [N m] |y| at most
    control_start: 0.5         # [s] simulated: baseline before, control after
    weights_every: 10          # /fxlms/weights (viewers) after each block holding a 10th tick
    secondary_path: ""         # empty: the shipped table of the transport, config/secondary_path[_harmonic]_mesh_force_estimate.csv
/**/recorder_node:
  ros__parameters:
    fxlms: true                # start once the FxLMS's weights publisher is matched
