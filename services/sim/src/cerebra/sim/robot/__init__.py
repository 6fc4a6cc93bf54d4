"""LeRobot robots in cerebra: the arm sim behind LeRobot's `Robot` interface (`cerebra_sim_arm`), and
`cerebra-robot-bridge`, which serves any LeRobot `Robot` over the Sim gRPC contract.

Kept import-light: the config module registers `cerebra_sim_arm` with LeRobot's `RobotConfig`, and
LeRobot's `make_robot_from_config` finds `CerebraSimArm` in `cerebra_sim_arm.py` by the config's name.
"""
