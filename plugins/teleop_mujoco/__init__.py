"""teleop_mujoco: a simulated UR5e-class robot and the paper tasks.

- ``assets/scene.xml``: the MJCF scene (arm from UR's DH table, 2F-85-class gripper,
  wrist F/T sensor, table, task fixtures); every number's source is written in the file.
- ``backend``: robot backends ``mujoco`` (physics) and ``kinematic`` (Pinocchio only), both
  driving the arm through ``console.ik``; ``scene`` binds the MJCF (ids, layout checks),
  ``wrench`` turns the F/T and accelerometer readings into the environment's wrench,
  ``contacts`` classifies contacts.
- ``tasks``: grasp tasks ``pick-place``, ``peg-in-hole`` (``tasks.grasp``) and path tasks
  ``circle``, ``heading`` (``tasks.paths``), DESIGN.md §12.
- ``oracle``: simulated operators ``oracle`` and ``oracle-sloppy`` for the ``passthrough``
  mapper, which validate the tasks and the backend independent of any scheme.

Registered through ``plugin.py`` (entry point ``mujoco``); heavy imports are lazy.
"""
