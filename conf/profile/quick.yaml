# The paper's networks and data, fewer epochs: minutes per run on a laptop CPU, still learns.
name: quick
epochs: 100
batch_size: 128
ilqr_iters: 5
seeds: 5
