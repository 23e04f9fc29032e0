"""Practice: the search of the scripted operator's strategies, ``adroit practice``.

* `rehearse`: strategies played at headings on one in-process driver, and scored;
* `search`: the searches (a (1+1) evolution strategy, CMA-ES, a coordinate search);
* `cell`: a strategy measured over a generalization-study cell, the coordinate search's score;
* `cli`: the subcommand's arguments, and the strategy library entry it writes.
"""

from adroit_learner_node.demo.practice.cli import add_arguments, run

__all__ = ["add_arguments", "run"]
