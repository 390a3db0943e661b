"""Post trajectory generation from intentions (docs/trajectory-generation.md): reference paths from the
lane graph, sampled temporal profiles along them, the weighted cost C = θ·(C_acc, C_centripetal,
C_collision) and the posterior prior · exp(-C) / Z. numpy only: it runs offboard in tuning and
evaluation and onboard in the runtime, one implementation for both."""
