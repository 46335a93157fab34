//! asha-operator: the operator station's bridge to the robot.
