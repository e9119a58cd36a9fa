"""The IMU-CWR scheme (DESIGN.md §8): three IMUs and a button drive the EEF by CWR.

Modules: ``frames`` (floating body frame, segment states, the per-tick twist),
``skeleton`` (the parameter-invariant 5-DOF arm), ``calibration`` (stand–stoop),
``mapper`` (``cwr``), ``lsl`` (``imu-lsl``), ``store``, ``cli``; the simulated operator
``imu-sim``: ``body`` (the IMUs' forward model), ``person`` (the seeded person),
``operator`` (their model of the scheme), ``behaviours`` (one planner per task) and
``sim`` (their mind and the source).
"""
