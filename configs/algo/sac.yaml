# SAC: min over all critics for both target and actor.
algo: sac
