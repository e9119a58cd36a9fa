"""UR e-Series over RTDE: the ``ur-rtde`` backend (SDU Robotics' ``ur_rtde``) and the local
controller simulator ``teleop ur-sim`` that the unmodified library connects to."""
