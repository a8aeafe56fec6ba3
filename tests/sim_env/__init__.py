"""The env: its API contract, behaviour, observations, cameras, planning and input checks."""
