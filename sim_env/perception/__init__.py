"""What the robots see: camera specs, the rendered and raycast cameras, the viewshed kernels and the agent maps."""
