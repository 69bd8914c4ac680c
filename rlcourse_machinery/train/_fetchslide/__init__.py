"""The parts of ``rlcourse train fetchslide`` (the command itself is `rlcourse_machinery.train.fetchslide`).

* `options`: the command line, its checks, and the command a run records;
* `runfolder`: the run folder and its checkpoints (what a fresh run refuses, what a resumed
  run restores, leftover temporary files);
* `results`: the CSV logs and the package versions a result records;
* `bufferfiles`: a HER run's replay buffer as chunk files beside the checkpoint
  (``--buffer-chunks``);
* `collect`: collecting episodes (and, with ``--eval-in-collector``, evaluating) for HER, in
  this process or in a second one, and the messages between the two;
* `loop`: the one training loop (clock, evaluations, checkpoints, stops) and the two
  algorithms it drives, DDPG+HER and the student report's elite method;
* `export`: shipping a finished run into ``rlcourse/data/fetchslide``.
"""
