# The appendix's networks, sample counts and horizons, trained to convergence.
name: paper
epochs: 500
batch_size: 128
ilqr_iters: 10
seeds: 20
