"""robot_bridge: what the Panda needs from a hand tracker (see docs/robot_bridge.md).

Modules: records (HandObservation, JointState, JointCommand, SeparationResult, ScaleDecision), panda_model
(load_panda), separation, ssm (ISO/TS 15066), stopping (Ruckig stop), monitor (SafetyMonitor, the one speed-scale
authority), trajectory (TrajectoryPlayer), port (RobotPort, SimulatedPanda), franka_port (real robot), bench.
Nothing heavy is imported here, so ``import robot_bridge.records`` stays cheap.
"""
