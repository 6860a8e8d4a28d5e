# Shared by every planner (each planner file includes this first).
plan_every: 25                # steps per planning cycle (global planning)
# Local planner: FMM from the goal with the obstacle-resistant cost
#   D_r <- D_r / (eps + min(tau, D_o) * lambda_o)   (D_o: distance to obstacles, cells)
obstacle_resistance: true     # `planner.obstacle_resistance=false` is the paper's ablation
resistance_eps: 0.001
resistance_tau: 4.0
resistance_lambda_o: 0.25
