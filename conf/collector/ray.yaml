# torchrl.collectors.distributed.RayCollector: remote collectors on Ray (docs/cluster.md).
kind: ray
workers: 2             # remote collectors (one CPU each, each steps env.batch worlds)
address: null          # null: local instance, 127.0.0.1 only, all CPUs; auto, host:port: a cluster
