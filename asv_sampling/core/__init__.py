"""Pure science of asv_sampling: no ROS, no MAVLink imports here."""
