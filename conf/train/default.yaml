# `ncm train`: PPO for a learned planner (ncm_cli/train/): planner=ncm (default), ans_cen or ans_decen
# (`planner.*` keys shape the model; an ANS planner's `train_defaults` replace the PPO keys below
# that the command line does not set); robots, seed, sim, episode.* apply to the rollouts.
# Defaults are the paper's appendix A and the authors' code (method notes).
scenes: procedural:small,middle,large:0-999   # [str] training scene set (never ../shared/scenes: refused)
workers: null                 # [int >= 1 | null] rollout processes; null: the CPU count
episodes_per_update: 12       # [int >= 1] whole episodes per PPO update (the paper: 12 parallel workers,
                              # one update per episode each)
updates: 1000                 # [int >= 0] total PPO updates (resume continues up to this); 0 with warmstart: the warm
                              # start alone (resume=... train.updates=N adds PPO later)
save_every: 10                # [int >= 1] checkpoint every this many updates (and at the end)
snapshot_every: 0             # [int >= 0] also keep the actor of every this many updates as model_u<N>.pt (model
                              # selection compares fixed snapshots); 0: only model.pt, the latest
init: null                    # [str | null] start from a model file (the actor) or a run's checkpoint.pt (actor and
                              # critic; the optimiser starts fresh). null: random weights
learner_threads: null         # [int >= 1 | null] torch threads for the PPO update; null: half the CPU count (at least 1).
                              # Threads stall badly on cores shared with other work: lower it then
device: auto                  # [auto | cpu | cuda] where the PPO update (actor + critic) runs; auto: cuda
                              # when torch sees a GPU. Rollouts stay on the CPU workers either way

# Warm start (ncm_cli/train/imitation.py): DAgger from a teacher planner before the first PPO update.
warmstart: null               # [str | null] the teacher: a planner of conf/planner (coscan, greedy, voronoi, mtsp, custom,
                              # or coscan_oracle, which sees the ground truth);
                              # null: PPO from the start
warmstart_planner: {}         # [dict] planner.* overrides for the teacher: +train.warmstart_planner.tour=tsp
warmstart_iterations: 10      # [int >= 1] DAgger iterations (each: collect, then fit; a checkpoint and warmstart_state.pt,
                              # the buffer and optimizer that resume= goes on with, after each)
warmstart_episodes: 12        # [int >= 2] episodes per iteration, in pairs on one scene and seed: teacher-driven and
                              # student-driven (the student's own states, labelled by the teacher)
warmstart_epochs: 4           # [int >= 1] passes over the buffer per iteration
warmstart_buffer: 5           # [int >= 1] iterations of decisions kept for fitting (DAgger's aggregate, bounded)
warmstart_minibatch: 64       # [int >= 1] decisions per gradient step
warmstart_lr: 1.0e-3          # [float > 0] actor learning rate while imitating (the critic keeps lr_critic)

# Reward per planning cycle: reward_step x steps in the cycle + reward_area x new open m2
# (ground-truth-masked coverage increase x ground-truth open area).
reward_step: -0.015           # [float] per step of the cycle (the time cost)
reward_area: 0.005            # [float] per m2 of newly explored open area

# PPO (CleanRL-style clipped surrogate).
epochs: 4                     # [int >= 1] passes over each update's decisions
minibatches: 12               # [int >= 1] fewer when a batch has fewer decisions
lr_actor: 5.0e-4              # [float > 0] Adam learning rate of the actor
lr_critic: 2.5e-5             # [float > 0] Adam learning rate of the privileged critic
adam_eps: 1.0e-5              # [float > 0] Adam epsilon
gamma: 0.99                   # [0 <= float <= 1] discount per decision, or per gamma_steps steps
gamma_steps: null             # [float > 0 | null] null: gamma and gae_lambda apply per decision, however long its cycle (event replans
                              # make cycles of 5-25 steps, about 7 on average); 25: per 25 steps, the paper's fixed
                              # cycle, so a cycle of k steps discounts by gamma^(k/25) (a semi-MDP)
gae_lambda: 0.95              # [0 <= float <= 1] GAE lambda
clip: 0.2                     # [float > 0] PPO ratio clip
clip_value: true              # [bool] clipped value loss (CleanRL's clip_vloss)
ent_coef: 1.0e-4              # [float >= 0] entropy bonus weight
vf_coef: 3.0                  # [float >= 0] value loss weight
max_grad_norm: 0.5            # [float > 0] global gradient-norm clip
norm_adv: true                # [bool] advantages normalised per mini-batch
episode_weight: 0.0           # [0 <= float <= 1] policy-loss weight of a decision ∝ (decisions of its episode) ** -this: 0 weighs
                              # every decision alike (long episodes dominate a mixed-bin batch), 1 every episode
                              # alike. Advantages stay normalised unweighted; the pg_loss of metrics.csv is weighted
target_kl: null               # [float > 0 | null] stop the epochs early above this approx KL (null: never)
chunk_elements: 3000000       # [int >= 1] padded activations per forward chunk (bounds learner memory)

# `ncm bench learn` (ncm_cli/train/bench.py): the PPO actor forward + backward on synthetic
# late-cycle snapshots of planner.bench.scene, built like `ncm bench plan`'s.
bench:
  decisions: 4                # [int >= 1] decisions per timed forward + backward
  frontiers: 150              # [int >= 1] frontier nodes per snapshot
  history_cycles: 150     # [int >= 0] past cycles: about 300 history robots and 300 history goals after dedup
  repeats: 5                  # [int >= 1] timed repeats; the figure is their median

# Privileged critic: CNN over explored / occupied / ground-truth open / robots at this size.
critic_size: 64               # [int >= 1] the critic's input planes are pooled to this side
critic_channels: [16, 32, 32, 32] # [list[int >= 1, len >= 1]] conv layers' channels
critic_hidden: 128            # [int >= 1] the FC layer after the convolutions
