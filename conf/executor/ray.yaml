# Every episode (and training rollout) as one Ray task (`pip install -e ".[ray]"`, docs/cluster.md).
# Results are the same as with executor=process: an episode depends only on its config, scene and seed.
name: ray               # [process | ray] executor=ray
address: null           # [str | null] an existing cluster: auto (the one `ray start --head` started on this machine,
                        # or $RAY_ADDRESS), host:6379 or ray://host:10001; null: start a private local Ray
                        # with `jobs` (train.workers) CPUs, shut down when the command ends
cpus_per_task: 1        # [float > 0] CPUs Ray reserves per episode: on a cluster the episodes running at once are
                        # its CPUs / this (`jobs` only sizes a local instance)
max_retries: 0          # [int >= -1] times Ray reruns an episode whose worker died or whose node was lost; 0: the first
                        # loss ends the run with the resume= command, as a dead worker process does
object_store_mb: 100    # [int >= 75] the local instance's shared-memory object store (configs, results, episode logs and
                        # rollout weights pass through it; Ray's minimum is 75); a cluster keeps its own
log_to_driver: false    # [bool] print the workers' stdout/stderr here (prefixed by Ray), over the progress bar;
                        # false: it stays in the Ray session logs (/tmp/ray/session_latest/logs on each node)
usage_stats: false      # [bool] Ray's anonymous usage reporting (and its notice) for the local instance
poll_s: 0.5             # [float > 0] seconds the driver waits on Ray at a time: a stop request (SIGTERM) acts within this
