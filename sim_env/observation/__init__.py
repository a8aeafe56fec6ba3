"""Per-agent observations: egocentric crops of the scene and intention channels, in declared channel order."""
