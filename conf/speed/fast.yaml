# The speed switches that help on any CPU (see conf/speed/exact.yaml): not bit for bit, so a
# recipe's numbers change. Off by default until they pass the learning check of
# docs/benchmarks.md. bfloat16 autocast is left out: it pays only where the hardware has bf16
# matrix units (AMX CPUs, CUDA); elsewhere it is emulated and slower (add speed.autocast=bf16).
fused_adam: true
fast_kernels: true
autocast: null
