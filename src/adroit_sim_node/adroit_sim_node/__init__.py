"""Simulated ADROIT hardware: a 24-joint, 40-cylinder pneumatic tendon hand.

ROS-free core (importable without rclpy): `settings` (`SimSettings`, every sim
setting, and `open_driver`), `model` (MjSpec builder), `pneumatics` (cylinder
pressure dynamics, the first-order law), `chamber` (the chamber law: an air
spring), `scenes` (scene and initial-state data), `mocap` (sensor noise and the
two-marker object estimate), `driver` (the `HandDriver` interface and its
registry), `mujoco_driver`, `mock_driver`, `render` (``adroit render``).
The ROS wiring is `sim_node` (with `node_params`, its parameters onto `SimSettings`).
"""
