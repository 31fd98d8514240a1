"""The robot and the ground as equations: parameters, kinematics, dynamics, contact, one time step."""
