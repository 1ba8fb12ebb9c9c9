# torchrl.collectors.MultiSyncCollector: `workers` processes, each with its own vectorised env.
kind: multi_sync
workers: 2             # worker processes (each steps env.batch worlds)
