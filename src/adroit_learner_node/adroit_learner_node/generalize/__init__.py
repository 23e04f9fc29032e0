"""Generalization across tube orientations (paper section 8): local policies, nearest neighbor, distilled networks.

* `settings`: the study's settings and its YAML study file (`data/study.yaml`, the default).
* `plan`: a study's headings, directory layout and evaluation trials.
* `stages`: the study's stages and the jobs they run in worker processes.
* `study`: ``adroit generalize``, the whole study with checkpoints, and `measure_cell`.
* `report`: its figures, tables, ``report.md`` and ``summary.json``.
* `stats`: intervals and paired comparisons, and ``adroit stats`` over several studies.
* `distill`: supervised training of the ReLU MLP policy from samples of local policies.
* `trials`: evaluation trials of many policies, in parallel, in process.
* `figures`: the success maps and tables in the paper's layout.
"""
