# The default generalization study (paper section 8): `adroit generalize --config FILE.yaml`
# reads a file like this one; a key left out keeps the value given here. The keys are those of
# `adroit_learner_node.generalize.settings.StudySettings`, which says what each one does.

# Tube headings: the centers of `conditions` equal cells over [-span_deg/2, span_deg/2] deg.
conditions: 10
span_deg: 180.0

# Each condition's local policy: learning iterations and episodes per iteration (paper: 10, N = 5),
# its KL budget per time step, and what an update over the budget does ("keep" or "nearest").
iterations: 10
samples: 5
kl_step: 0.1
over_budget: keep
# Learn from episodes spread over the condition's whole cell (false: at its heading alone).
learn_cell: true
# The first controller: "teleop" (the teleop law that made the demonstration, a feedback
# controller) or "commands" (the demonstration's commands with small noise, as the paper).
local_init: teleop
# Its exploration variance, valve units^2 (std 0.003: wider noise on the commands integrates
# into pressures that drop the tube).
local_variance: 1.0e-5

# Trials per evaluation, and per cross-validation cell (null: trials // 5, at least 2).
trials: 100
cv_trials: null

# The networks' data: episodes of each local policy, their exploration noise (times the
# policy's own), whether they start over the condition's cell, and which of them are used
# ("all" or "successful").
nn_samples: 50
nn_noise_scale: 1.0
nn_data_cell: true
network_samples: all
# Gain augmentation: perturbed copies of every step labeled by the local controller (0: none),
# within this many times the spread of the local policy's samples.
nn_augment: 4
nn_augment_scale: 1.0
# Trainings per network: keep the best of `nn_seeds` in `nn_select_trials` closed-loop trials,
# or average `nn_ensemble` into one wider network (one of the two must be 1).
nn_seeds: 1
nn_select_trials: 30
nn_ensemble: 3
# The networks also take the episode's control step (false: time-invariant, as the paper's).
nn_time: true
# Training epochs: the step size decays along a cosine over them (early stopping may end sooner).
max_epochs: 6
# Where the networks train: auto (a GPU when torch sees one), cpu or cuda. No result's meaning
# depends on it; a GPU's networks differ from the CPU's by rounding.
device: auto

# Episode length in control steps (null: the demonstration's), and the initial-state noise of
# every trial and of the caveat study (fractions of each variable's range).
horizon: null
init_noise: 0.01
caveat_noise: 0.05

# Study seed (0..999), and rollout videos at this many named conditions (0..4; no result depends on them).
seed: 0
videos: 4

# The networks to distill (paper figures 17-20): inputs (full_state, proprio_touch or proprio),
# size, and the paper's figure and result that the report quotes beside ours.
networks:
  - name: nn_full
    selector: full_state
    hidden_layers: 6
    width: 150
    paper_figure: "17"
    paper_success: null
    paper_note: below nearest neighbor (no number given)
  - name: nn_blind_touch
    selector: proprio_touch
    hidden_layers: 6
    width: 150
    paper_figure: "18"
    paper_success: 0.74
    paper_note: 74 %
  - name: nn_small
    selector: proprio_touch
    hidden_layers: 4
    width: 80
    paper_figure: "19"
    paper_success: null
    paper_note: clearly below the 6x150 network
  - name: nn_proprio
    selector: proprio
    hidden_layers: 6
    width: 150
    paper_figure: "20"
    paper_success: null
    paper_note: nearly the same as with touch (~74 %)
