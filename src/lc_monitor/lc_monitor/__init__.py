"""lc_monitor package."""
