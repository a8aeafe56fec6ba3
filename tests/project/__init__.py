"""The project as a user meets it: import, commands, the README's main job and the docs."""
