"""Physics-engine validation in MuJoCo: a foot that can slide, lift and tip on a sole plate carried by
HOAP-3's four FSRs per foot, servos with torque limits, a chair, and the compiled C controller in the
loop at 1 kHz (docs/simulation.md).  ``mujoco`` is the optional extra ``[sim]``."""
