# SLURM via hydra-submitit-launcher:  python -m ergn_rl.train -m hydra/launcher=slurm algo=dqn,ergn seed=0,1,2
# Edit partition/time for your cluster.
defaults:
  - submitit_slurm
timeout_min: 120       # wall-clock limit per job
cpus_per_task: 4       # CPU cores per job
gpus_per_node: 0       # GPUs per job (set device=cuda when > 0)
tasks_per_node: 1
mem_gb: 16             # memory per job
nodes: 1
partition: null        # your SLURM partition
