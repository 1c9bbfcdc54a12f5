"""Stage 2: the design as a kinematic chain and as a MuJoCo model (MJCF built with MjSpec)."""
