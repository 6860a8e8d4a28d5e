defaults:
  - _common
  - _self_

# NeuralCoMapping (CVPR 2022): mGNN affinity + Sinkhorn assignment. See ncm_cli/ncm/.
name: ncm                 # [str] the planner's name (planner=ncm); its label unless `label` is set
checkpoint: null          # [str | null] a model file (model.pt / checkpoint.pt) or a `ncm train` run dir;
                          # null: the bundled ncm_cli/ncm/models/ncm_default.pt
affinity: neural          # [neural | geodesic | correlation] neural: the mGNN's robot->frontier edge logits (the paper);
                          # geodesic: -geodesic distance, nothing learnt (ablation);
                          # correlation: dot product of final robot / frontier features (ablation)
history: true             # [bool] history-robot and history-goal nodes (false: the paper's ablation)
sample: false             # [bool] false: deterministic one-to-one assignment (Hungarian on the log Sinkhorn
                          # output); true: each robot samples from its Sinkhorn row (the PPO action)
distance_tiebreak: 0.0    # [float >= 0] deterministic only: the Hungarian step scores log Sinkhorn output minus this
                          # x (robot-frontier geodesic metres / dist_scale_m). Beyond dist_scale_m x
                          # dist_clip the network's inputs are all alike; a small value lets the true
                          # distance decide the near-ties there. 0: the network alone (the default)
hold_goal_order: true     # [bool] deterministic only: a plan that hands the robots exactly the goals they
                          # already have, in another order, keeps the order they have. Without it, far
                          # goals (beyond dist_scale_m x dist_clip the inputs are alike) can be swapped
                          # plan after plan and never reached. false: always the network's order
hold_goals: false         # [bool] the shared near-tie guard (_common.yaml) is off: hold_goal_order above is
                          # ncm's own, so the bundled model plays as it was trained and scored
local_radius_m: null      # [float > 0 | null] a robot chooses only among frontier nodes within this geodesic distance (metres)
                          # when it has any (the authors' code masks beyond ~10 m); null: all reachable nodes
replan_on_events: true    # [bool] the CoScan triggers (goal reached / no longer a frontier / one goal left)
threads: 1                # [int >= 1] torch CPU threads for the planner: tiny graphs run fastest on one

# Graph inputs (a model must be used with the values it was trained with; dist_clip may be raised).
history_cell_m: 0.4       # [float > 0] history nodes are de-duplicated on cells of this size
dist_scale_m: 5.0         # [float > 0] geodesic edge input: 1.0 = this many metres ...
dist_clip: 3.0            # [float > 0] ... clipped at this value (unreachable history pairs get it too). A model
                          # may run with a larger value than it was trained with (its distance
                          # embedding goes on past the trained range, same weights), not a smaller one
history_downsample: 3     # [int >= 0] map cells per side of the grid for frontier <-> history-goal fields
                          # (0: the geodesic grid); fields come from whichever set is smaller.
                          # 3 = 30 cm cells on a 10 cm map: walls inflated to >= 5 cells (geodesic.inflate_m 0.2) never leak
                          # (4 = 40 cm leaks through about half of them). Robot fields
                          # (robot-frontier, robot-history-robot) always use the geodesic grid.
history_fields_max: 8     # [int >= 0] at most this many frontier <-> history-goal fields per plan (0: no cap):
                          # more sources are pooled, each member's distance = its representative's
                          # + the straight line between them
history_max_nodes: null   # [int >= 0 | null] at most this many history robots, and as many history goals, in the graph.
                          # Past it the history is de-duplicated again on coarser cells (history_cell_m
                          # x 1.19^k, the finest that fit), so every place the team has been keeps a
                          # node nearby. 0: no cap (the paper; the office_g episode had 1,500 + 2,000
                          # history nodes by step 6,000, and the network's cost grows with their square).
                          # null: the loaded model's value (files saved before this key: 0, so the
                          # bundled model runs unbounded, as trained); a number must be the model's
new_model_history_max_nodes: 64  # [int >= 0] history_max_nodes of a model built here (ncm train) while that is null.
                          # 64: on office_g every stored node stays within 2-3 m (mean) of a kept one,
                          # and `ncm bench learn` costs about a quarter of what the unbounded graph does

# Architecture (paper appendix A; stored in a checkpoint and checked when loading it).
type_encoding: onehot     # [onehot | scalar] onehot: (x, y) + 4-way one-hot node type (f_init 6-32-...);
                          # scalar: (x, y) + type / 3 in one flag (the paper's 3-32-...)
hidden: 32                # [int >= 1] node feature size
init_dims: [32, 64, 128, 256]   # [list[int >= 1]] f_init hidden widths (then -> hidden)
blocks: 3                 # [int >= 1] N_l blocks of intra + inter graph ops
heads: 4                  # [int >= 1] intra-graph attention heads
edge_hidden: 32           # [int >= 1] f_edge 96-32-1 (96 = q + k + embedded distance)
dist_embed: 32            # [int >= 1] distance embedding MLP 1-32-32
norm: layer               # [layer | none] after each hidden FC layer (BatchNorm is fragile on
                          # tiny variable-size graphs, so LayerNorm replaces the paper's BN)
sinkhorn_iters: 5         # [int >= 1] log-domain Sinkhorn iterations
sinkhorn_scale: 15.0      # [float > 0] affinity logits are multiplied by this before Sinkhorn
dustbin_init: 1.0         # [float] initial (learnable) dustbin score; the geodesic ablation keeps it

# `ncm bench plan` (ncm_cli/ncm/bench.py): a synthetic snapshot with this many frontier nodes.
bench:
  scene: procedural:mp3d-large:0 # [str] the scene the snapshot is cut from
  robots: 3               # [int >= 1] robots in the graph
  frontiers: 300          # [int >= 1] frontier nodes in the graph
  history_cycles: 20      # [int >= 0] past planning cycles (3 history robots + 3 goals each, before dedup)
  explore_radius_m: 3.0   # [float > 0] the map is explored in discs of this radius around random free points
  repeats: 10             # [int >= 1] timed plans; the figure is their median
  large_map:              # `large_map` in the output: office_g's size, late in an episode
    scene: ../shared/scenes/ipa/office_g.yaml  # [str | null] 2,862 m2 open; relative to the working directory,
                          # like the eval scenes (null: leave the case out)
    explored_frac: 0.8    # [0 < float <= 1] the explored area grows out from the robots' start to this share of the open area
    frontiers: 150        # [int >= 1] at most this many frontier nodes (the real episode: 70-180 mid-episode)
    history_cycles: 1200  # [int >= 0] about 3,600 history robots + 3,600 goals before the cap (the real seed-0
                          # episode had 1,300 + 1,800 a third of the way through)
    repeats: 5            # [int >= 1] timed plans of the large case
