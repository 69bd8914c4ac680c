"""``rlcourse train fetchslide``: train a FetchSlide policy with DDPG+HER or the student
report's elite method.

    rlcourse train fetchslide --algo her --steps 1000000 --run-dir runs/her [--resume]
    rlcourse train fetchslide --algo elite --run-dir runs/elite [--resume]

The elite method's defaults are the student report's settings (T = 200 steps per
trajectory, D = 100 trajectories per iteration, 400 iterations, random actions for the
first 50, the top 30% as the elite, a buffer of 100 successes). The run folder, outside the
package, receives ``checkpoint.pt`` (everything needed to continue, written at the start,
after the first round and every few minutes), ``eval.csv``, ``policy.pt``,
``best_policy.pt``, ``snapshots/`` (HER) and ``iterations.csv`` (elite). ``--resume``
continues the run: steps, training and CPU time accumulate across sessions, and the elite
method keeps its optimizer state and buffer (``--forget-on-resume`` drops them, as the
report's restarts did). ``rlcourse train fetchslide-export`` publishes a finished run.

HER's speed levers, each off by default: ``--actor-delay K`` (a hyperparameter),
``--eval-in-collector`` (evaluations in the collecting process, off the training core) and
``--buffer-chunks`` (checkpoints append the newly stored episodes to ``buffer/`` instead of
rewriting the whole replay buffer); ``rlcourse bench fetchslide-speed`` measures them.

The parts live in `rlcourse_machinery.train._fetchslide`: `options` (command line; the HER options
are made from `rlcourse.deep.ddpg.HERConfig`), `runfolder` (run folder and checkpoints),
`bufferfiles` (the chunked replay buffer), `collect` (the collectors), `loop` (the training
loop and the two algorithms), `results` (CSV logs), `export`.
"""

from rlcourse_machinery.train._fetchslide.export import export, export_arm, export_elite  # noqa: F401
from rlcourse_machinery.train._fetchslide.loop import EVAL_SEED_START, evaluate, run  # noqa: F401
from rlcourse_machinery.train._fetchslide.options import add_arguments  # noqa: F401
from rlcourse_machinery.train._fetchslide.runfolder import CHECKPOINT, SNAPSHOTS  # noqa: F401

