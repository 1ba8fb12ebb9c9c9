# The paper's scenario (the defaults of docs/environment.md). Every rule parameter is a field here.
size: 30               # L: the map is L x L cells
uavs: 10               # N: number of UAVs
max_steps: 200         # episode length
comm_range: 4.0        # UAVs within this Euclidean distance are adjacent
explore_radius: 0      # Chebyshev radius explored around a UAV (0: its own cell)
energy_init: [20, 40]  # initial energy, integer drawn uniformly from this closed range
energy_cost: 1         # energy a healthy UAV spends per step
rescue_range: 1.0      # a healthy UAV within this distance rescues a faulty one
rescue_energy: 20      # energy a rescued UAV receives
new_cell_reward: 10.0  # reward per newly explored cell (split among the UAVs that found it)
barrier_penalty: 10.0  # penalty per attempt to leave the map
global_scale: 100.0    # global reward = (explored - L*L) / global_scale
view_radius: 1         # radius of the explored-map patch in the observation ((2r+1)^2 cells)
sense_radius: 15       # reach of the 4 directional unexplored-fraction sensors in the observation
                       # (15: half the map, so a UAV with nothing unexplored nearby still sees where to go)
position_bits: 6       # bits of the binary x and y codes (null: ceil(log2 size)); 6 lets a policy trained
                       # at L = 30 run on maps up to 64 x 64 (evaluate env.size=40)
beacon_radius: 15      # reach of the nearest-healthy / nearest-faulty UAV beacons in the observation
                       # (0: off; they reach past comm_range, so lost UAVs stay findable)
unexplored_beacon_radius: 0  # reach of the offset to the nearest unexplored cell in the observation (0: off)
frontier_sensors: true # the 4 unexplored-fraction sensors in the observation (false: left out, no summed-area table)
near_offsets: true     # neighbours within one cell at their exact offset + 8 far directions (false: 8 directions + same cell)
fault_rate: 0.0        # per-step probability that a healthy UAV breaks down (energy kept, faulty until rescued);
                       # a number or [low, high] drawn per world at each reset; 0: off (the paper's battery faults only)
loss_prob: 0.0         # probability that a fault event (either cause) is permanent: the UAV is lost; number or [low, high]
link_drop: 0.0         # per-step probability that a pair within comm_range is out of contact; number or [low, high]
batch: 32              # worlds stepped in parallel by one vectorised environment
