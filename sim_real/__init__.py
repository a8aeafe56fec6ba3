"""Real robots at the edge of the package: fiducial-marker poses, the mirrored env, the robot driver protocol, the
host-side controller with its safety layer, and a loopback robot and synthetic camera to test it all without
hardware (docs/real_robots.md). The env's core never imports this package."""
