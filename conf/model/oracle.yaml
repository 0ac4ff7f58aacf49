# The same iLQR on the true dynamics in the true state: the upper bound of every table.
name: oracle
params: {}
