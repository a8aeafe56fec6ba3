"""The env in other libraries: TorchRL, SuperSuit and RLlib."""
