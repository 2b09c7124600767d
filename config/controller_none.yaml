# No torque-ripple controller: the baseline (plant, PID and recorder only).
# Use after rig.yaml: --params-file rig.yaml --params-file controller_none.yaml
plant_node:
  ros__parameters:
    fxlms: false               # nobody answers /drive/torque_ripple: the ripple is zero
