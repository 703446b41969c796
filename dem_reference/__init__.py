"""dem_reference package."""
