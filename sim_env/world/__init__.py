"""The physics world: PyBullet client, bodies and named queries."""
