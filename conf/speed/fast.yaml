# The speed switches that help on any CPU (see conf/speed/exact.yaml): not bit for bit, so a
# run's numbers change within the recipe's spread. They passed the learning check of
# docs/benchmarks.md (3 seeds of ERGN-LSTM guide_margin inside the exact seeds' intervals; for
# MAPPO's critic, 3 seeds of MAPPO no_rescue_credit: CHECK=mappo bash scripts/speed_check.sh) and
# stay off by default so that the committed tables regenerate bit for bit. bfloat16 autocast is
# left out: it pays only where the hardware has bf16 matrix units (AMX CPUs, CUDA); elsewhere it
# is emulated and slower (add speed.autocast=bf16).
fused_adam: true
fast_kernels: true
autocast: null
