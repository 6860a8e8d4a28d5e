defaults:
  - _common
  - _self_

# ANS-Cen (paper section 5.2): one Active Neural SLAM global policy sees the fused map with every
# robot's position and trajectory and outputs all N goals (a Gaussian over 2N numbers). A model
# fits the team size it was trained for. See ncm_cli/ans/ and docs/ans.md.
name: ans_cen             # [str] the planner registry key (planner=ans_cen)
label: ans-cen              # [str | null] results and logs (a label may not hold '_': it names log files)
checkpoint: null          # [str | null] a model file (model.pt / checkpoint.pt) or an `ncm train` run dir;
                          # null: the bundled ncm_cli/ans/models/ans_cen_default.pt
sample: false             # [bool] false: the Gaussian's mean (evaluation); true: a sample (the PPO action)
threads: 1                # [int >= 1] torch CPU threads for the planner
goal_projection: reachable  # [reachable | known | frontier | none] the regressed goal moves to the nearest cell the robot can reach (docs/ans.md):
                          # reachable: through free or unknown space (as the local planner plans);
                          # known: through explored free space only; frontier: the nearest known one
                          # next to unknown space; none: as regressed (the release, for comparison)
goal_clearance_m: 0.23    # [float >= 0] a goal keeps this far from obstacles: the local planner's margin
                          # (robot.radius 0.18 + local_inflate_extra_m 0.05)
min_goal_distance_m: 0.5  # [float >= 0] a projected goal nearer its robot than this would leave it standing (the
                          # release stalls there): it goes to the reachable frontier cell nearest the
                          # regressed point instead (> episode.goal_reached_m, so that it moves)
given_up_radius_m: 1.0    # [float >= 0] a goal the robot gave up on (no way there): no goal this close to it ...
given_up_memory_steps: 100  # [int >= 0] ... for this many steps (as episode.unreachable_goal_memory_steps)

# Network and inputs of a new model (`ncm train`); a loaded model keeps the values it was built with.
window_m: 24.0            # [float > 0] local window side: G = window_m / mapping.cell_m cells (240 on a 10 cm map)
mark_radius: 1            # [int >= 0] current / past locations are (2r + 1)^2 squares (the release: 3 x 3)
orientation_bins: 72      # [int >= 1] 5 degree heading bins ...
orientation_embed: 8      # [int >= 1] ... embedded in 8 numbers (the release's Embedding(72, 8))
channels: [32, 64, 128, 64, 32]   # [list[int >= 1, len >= 1]] the 3x3 convolutions after the input MaxPool2d(2)
pooled_convs: 3           # [int >= 0] a MaxPool2d(2) after each of the first this many convolutions: the
                          # release's 3 (input side / 16 in all); 4 adds one after the fourth
hidden: 256               # [int >= 1] the two fully connected layers
log_std_init: 0.0         # [float] initial log standard deviation of the Gaussian (a learnt parameter)

# `ncm train planner=ans_cen` takes these train.* values unless given on the command line:
# the ANS release's PPO hyper-parameters (the network has its own critic head, so lr_critic and
# the privileged critic are not used).
train_defaults:
  lr_actor: 2.5e-5        # [float > 0] Adam learning rate (actor and its critic head)
  epochs: 4               # [int >= 1] passes over each update's samples
  clip: 0.2               # [float > 0] PPO ratio clip
  ent_coef: 0.001         # [float >= 0] entropy bonus weight
  vf_coef: 0.5            # [float >= 0] value loss weight
  gamma: 0.99             # [0 <= float <= 1] discount per decision (one plan)
