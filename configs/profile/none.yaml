# No profile: every switch at the schema's default (dea_mjx/config.py), the paper's reading of
# SAC. `profile=none` on the command line undoes a regime's own profile (massive: brax).
{}
