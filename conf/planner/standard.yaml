# @package _global_
# The harness's standard planner: the schema's plan.* (one guess with a feedback warm start, the
# normalised latent cost Q = I / |z0 - zg|^2, R = 0.01 I / |u_max|^2), the domain's look-ahead
# (env.mpc_horizon) and the profile's iLQR iterations. Every domain's default but pendulum_lift's;
# planner=standard gives it there too (docs/design.md, Planner presets).
