# persmon experiment docs/experiments/example.yaml --out out/experiment/example
maps: [../../../shared/benchmarks/patrolling_sim_maps/grid.graph,
       ../../../shared/benchmarks/patrolling_sim_maps/cumberland.graph]
graph_latency: 3600        # r(v) of every vertex of a .graph map (the walk planners need one)
algorithms: [hcr, cgg, dtag, tsp-spacing]
robots: [2, 4, 8]
seeds: [0, 1, 2]
duration: 3600             # sim s per run
