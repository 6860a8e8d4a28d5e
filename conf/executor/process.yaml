# Where sweep episodes (eval, ablate, generalize) and training rollouts run: `jobs` (train.workers
# for training) spawned worker processes on this machine; 1 runs them in the ncm process itself.
# executor=ray runs them as Ray tasks instead, on a local instance or a cluster (docs/cluster.md).
name: process           # [process | ray] executor=process (the default)
