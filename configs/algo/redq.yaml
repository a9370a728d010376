# REDQ: target = min over a random subset of 2 target critics, actor = ensemble mean.
algo: redq
redq_subset_size: 2
