"""Short column names that ``afcjax map`` accepts for --x / --y / --facet / --metric (no imports, so the
CLI can list them in ``map --help`` without loading pandas and matplotlib)."""

# Short names accepted for --x / --y / --facet / --metric: the first of the columns that exists.
ALIASES = {
    "k": ("terrain.stiffness", "terrain.args.stiffness"),
    "c": ("terrain.damping", "terrain.args.damping"),
    "x_fc": ("gait.final_com_x",),
    "L_S": ("gait.step_length",),
    "u_fd": ("policy.desired_speed", "policy.afc.desired_speed"),
    "width": ("terrain.args.width",),
    "strategy": ("strategy", "controller"),
    "controller": ("controller",),
}
