"""graspdb: grasp databases for multi-fingered hands (offline builder + real-time service)."""

__version__ = "0.1.0"
