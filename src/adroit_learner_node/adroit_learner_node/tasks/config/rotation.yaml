# Learner configuration of the rotation task, loaded by default for it
# (tasks.task_config; an explicit --config replaces it). Why: docs/learner.md (Rotation).
init_policy:
  # Valves integrate: a command u held for 50 ms moves a pressure 1 - exp(-2.5|u|)
  # of the way to supply or exhaust, and nothing pulls it back (no air spring).
  # The default 0.1 flails the hand and drops the tube in every sample; 3e-4
  # (std 0.017) still spreads the final yaw over tens of degrees.
  variance: 3.0e-4
traj_opt:
  # With that small a covariance the mean moves little per unit of KL; 1.0 per
  # step lets it move about twice as fast as the default 0.5.
  kl_step: 1.0
prior:
  # One Gaussian over the pooled tuples (the single-Gaussian prior). Measured only
  # together with the two changes above; the GMM was not compared on its own.
  kind: gaussian
