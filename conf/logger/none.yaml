# No external logger: only metrics.csv and the log lines.
backend: none
project: ergn_rl       # unused
