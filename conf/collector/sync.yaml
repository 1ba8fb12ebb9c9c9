# torchrl.collectors.Collector over one vectorised environment in this process.
kind: sync
workers: 1             # unused by sync
