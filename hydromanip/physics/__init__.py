"""The physics layer: trajectory and IK, kinematics, dynamics, hydraulics, measures, feasibility."""
