"""What is measured on runs: spectra and order levels, order tracking, the what-if on
a recording, robustness, the paper's reproduction, operating-map sweeps and the
emulated CAN loop."""
