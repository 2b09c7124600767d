# No torque-ripple controller: the baseline (plant, PID and recorder only).
# Use after rig.yaml: --params-file rig.yaml --params-file controller_none.yaml
/**/plant_node:
  ros__parameters:
    fxlms: false               # nobody sends a ripple command: the ripple is zero
/**/recorder_node:
  ros__parameters:
    fxlms: false               # no weights to wait for
