"""The simulated two-hand rig: asset loading, scene composition (MjSpec) and the stepping backends."""
