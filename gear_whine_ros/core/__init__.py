"""What every layer may use: the errors, the options machinery (documented, checked
parameter dataclasses), parameter files, the shipped resources, numba's setup and
progress lines. Nothing here knows the rig."""
