# TorchRL CSVLogger: one CSV per metric under <run dir>/logs (metrics.csv is always written too).
backend: csv
project: ergn_rl       # experiment group name
