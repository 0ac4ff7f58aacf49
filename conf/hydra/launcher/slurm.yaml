# SLURM through hydra-submitit-launcher: one job array per sweep, one run per task.
#   rce-bench sweep experiment=table1 profile=paper hydra/launcher=slurm \
#     hydra.launcher.partition=NAME [threads=4] [device=cuda hydra.launcher.gpus_per_node=1]
# (plain hydra/launcher=submitit_slurm works too, with submitit's defaults). The command waits for
# the array; runs are resumable, so if it is stopped, the same command later does what is missing
# and `rce-bench table table1` builds the table from what is there. results_dir must be on a
# filesystem the nodes share.
defaults:
  - submitit_slurm

cpus_per_task: ${threads}     # the run's torch threads (the experiments set threads=1)
mem_gb: 16                    # arm's 30000 two-frame 128x128 pairs (x, x_next): ~2 GB uint8
timeout_min: 1440             # paper profile on the larger domains: hours per run on a CPU
array_parallelism: 64         # runs at once
setup:
  - export MUJOCO_GL=egl      # headless rendering on the nodes (Mesa llvmpipe without a GPU)
