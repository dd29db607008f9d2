"""pid_controller package."""
