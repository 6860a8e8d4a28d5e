# `ncm ablate ablate=bundled`: the planner as configured (the bundled default model, or
# planner.checkpoint=<your model>) against the variants that need no other model. The two that
# change the network are skipped, with the `ncm train` command for each, until
# ablate.variants.<name>.checkpoint names a model trained with that setting.
name: bundled   # [str] this set's name (recorded in a run's run.yaml, so that a resume uses the same set)
scenes: procedural:mp3d-small,mp3d-middle:0-4   # [str] used unless scenes= / scene= is given
variants:            # [dict[dict]] variant -> planner.* settings; results are labelled ncm-<variant> (full: ncm)
  full: {}                # the planner as configured
  geodesic: {affinity: geodesic}                  # -geodesic distance as the affinity, nothing learnt
  no-resistance: {obstacle_resistance: false}     # local planner without the obstacle-resistant cost
  correlation: {affinity: correlation, checkpoint: null}  # needs a model trained with this setting
  no-history: {history: false, checkpoint: null}          # (`ncm train planner.history=false`)
# The paper's MP3D ablation (steps; method notes), printed beside ours as change vs full.
paper_steps: {full: 661.7, geodesic: 785.5, correlation: 1045.6, no-history: 729.5, no-resistance: 792.7}  # [dict[float > 0]]
