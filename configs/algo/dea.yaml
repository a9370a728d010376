# Directional Ensemble Aggregation: learned kappa-bar (targets) and kappa (actor).
algo: dea
