# Uniform random actions: the lower bound of every table.
name: random
params: {}
