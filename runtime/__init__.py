"""Real-time grasp service: numpy-only evaluation (never imports casadi, torch or sklearn)."""
