# Tiny nets, a few hundred samples, 2 epochs, a short horizon: seconds per run, for CI.
name: smoke
epochs: 2
batch_size: 64
width_scale: 0.1
n_train: 300
n_test: 100
T: 8
mpc_horizon: 5
ilqr_iters: 2
seeds: 2
