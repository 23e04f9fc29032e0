"""Demonstrations: the scripted operator, rosbag2 MCAP recordings of demonstrations, and loading them.

* `trajectory.DemoTrajectory`: the one demonstration type, on the controller's grid.
* `record` (`adroit demo record`): `bag` records a running graph's glove, joint,
  cylinder, tactile, mocap and valve-command topics (`topics`) into a rosbag2 MCAP
  file; `record_scripted` brings up the pickup graph with the scripted operator
  (`operator`, as a node `operator_node`) and records one demonstration.
* `loader.load_demonstration` turns such a file (`recording`: reading and validating
  it) into states, controls and the hand-pose trajectory on the controller's grid
  (`resample`); `replay.load_demo` as the learner uses it. The file format is
  described in docs/demonstrations.md.

The package imports nothing itself: import the module you need.
"""
