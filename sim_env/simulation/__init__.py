"""The simulation: the episode lifecycle, placement and the asynchronous macro-action loop."""
