"""friction_plant package."""
