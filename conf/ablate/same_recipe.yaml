# `ncm ablate` (default): the paper's Table 4 with one model per variant, every model trained by
# the same recipe and for about as long (ncm_cli/ncm/models/ablation.md, which lists what still
# differs): DAgger from CoScan for 3 iterations, then PPO to update 26 (no-history: 28).
# Each variant names its model, so planner.checkpoint does not apply here (`ablate=bundled` ablates
# the planner as configured, e.g. your own model).
name: same_recipe   # [str] this set's name (recorded in a run's run.yaml, so that a resume uses the same set)
scenes: procedural:mp3d-small,mp3d-middle:0-19  # [str] used unless scenes= / scene= is given; no model trained
                                                # on these (training: seeds 1000-1999). 40 episodes: with
                                                # 10 a change's standard error is about 7 points
variants:            # [dict[dict]] variant -> planner.* settings; results are labelled ncm-<variant> (full: ncm)
  full: {checkpoint: "bundled:ablation_full"}                              # the learnt affinity, with history
  geodesic: {affinity: geodesic}                                           # -geodesic distance, nothing learnt
  no-resistance: {obstacle_resistance: false, checkpoint: "${ablate.variants.full.checkpoint}"}  # the full model, local planner without the obstacle-resistant cost
  correlation: {affinity: correlation, checkpoint: "bundled:ablation_correlation"}  # dot product of final features as the affinity
  no-history: {history: false, checkpoint: "bundled:ablation_no_history"}           # no history-robot / history-goal nodes
# The paper's MP3D ablation (steps; method notes), printed beside ours as change vs full.
paper_steps: {full: 661.7, geodesic: 785.5, correlation: 1045.6, no-history: 729.5, no-resistance: 792.7}  # [dict[float > 0]]
