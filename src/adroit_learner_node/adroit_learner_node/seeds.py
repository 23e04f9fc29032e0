"""The one seed scheme: every seed the learner, the evaluations and the studies draw.

A seed is an integer handed to the sim (initial state and sensor noise) and to the
controller (exploration noise); the sim accepts seeds below 2**31 - 1. Each kind of
episode draws from its own disjoint block, so no evaluation trial replays a training
episode:

    learning episode     run_seed * 10_000 + iteration * samples + j        (< 2e9 for run seeds < 200_000)
    local policy's run   study_seed * 100 + condition                       (a run seed, as above)
    network training     study_seed + 1000 * member                         (torch's seed)
    study test trial     900_000 + trial
    evaluation trial     eval_seed * 100_003 + trial
    generalization trial 1_000_000 + study_seed * 1_000_000 + block * 1000 + k

Headings and other random draws use numpy SeedSequences keyed by a tuple of the
owning seed and a stream word (`stream`).
"""

from __future__ import annotations

import numpy as np

LEARNING_STRIDE = 10_000
"""Episodes per run seed."""
HEADING_STREAM = 0x9A3
"""Second word of a learning episode's heading draw, so that it is not the noise's draw."""
STUDY_TEST_BASE = 900_000
"""Test trials of the section 6 studies (figures 6 and 7), apart from every training seed."""
EVALUATION_STRIDE = 100_003
"""Trials per evaluation seed (distinct, < 2**31 for evaluation seeds < 20_000)."""
GENERALIZATION_BASE = 1_000_000
"""Generalization trials start here, apart from every learning run's."""
GENERALIZATION_STRIDE = 1_000_000
"""Trials per generalization study seed."""
GENERALIZATION_BLOCK = 1000
"""Trials per block of a generalization study (one block per evaluation)."""
GENERALIZATION_SAMPLE_BLOCK = 900
"""First block of the network-data samples: block 900 + condition."""


def learning_episode(run_seed: int, iteration: int, samples: int, j: int) -> int:
    """Noise and initial-state seed of sample `j` of `iteration` in a learning run."""
    return run_seed * LEARNING_STRIDE + iteration * samples + j


def study_test_trial(trial: int) -> int:
    """Initial-state seed of test trial `trial` of a section 6 study."""
    return STUDY_TEST_BASE + trial


def evaluation_trial(eval_seed: int, trial: int) -> int:
    """Seed of trial `trial` of `adroit evaluate --seed eval_seed`."""
    return eval_seed * EVALUATION_STRIDE + trial


def generalization_block(study_seed: int, block: int) -> int:
    """First seed of evaluation block `block` of a generalization study."""
    return GENERALIZATION_BASE + study_seed * GENERALIZATION_STRIDE + block * GENERALIZATION_BLOCK


def generalization_sample(study_seed: int, condition: int, k: int) -> int:
    """Seed of network-data sample `k` of local policy `condition`."""
    return generalization_block(study_seed, GENERALIZATION_SAMPLE_BLOCK + condition) + k


def local_policy_run(study_seed: int, condition: int) -> int:
    """Run seed of the local policy of `condition` in a generalization study."""
    return study_seed * 100 + condition


def network_training(study_seed: int, member: int) -> int:
    """Seed of training `member` of a network (an ensemble member, or one of several tries)."""
    return study_seed + 1000 * member


def stream(*key: int) -> np.random.Generator:
    """A generator for the random draw named by `key` (owning seed, stream word, ...)."""
    return np.random.default_rng(np.random.SeedSequence(key))


EVALUATION_HEADING_STREAM = 7
"""Second word of the draw of `adroit evaluate --random`'s headings."""


def uniform_headings(n: int, lo: float, hi: float, *key: int) -> list[float]:
    """`n` headings (deg) uniform in [lo, hi), drawn from the stream `key` (`stream`)."""
    return [float(a) for a in stream(*key).uniform(lo, hi, n)]
