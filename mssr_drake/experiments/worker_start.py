"""What the studies' fork server imports before it forks a worker
(:data:`mssr_drake.analysis.montecarlo.WORKER_PRELOAD`, by name): the studies — pydrake, the
diagram's systems — and the compiled kernels loaded (:func:`mssr_drake.compiled.warm_up`), once, for
every worker forked from it (a spawned worker paid both in its first sample: half a second
more than the others)."""

import mssr_drake.experiments.studies  # noqa: F401
from mssr_drake.compiled import warm_up

warm_up()
