"""Adapters to other people's stacks. Each submodule imports its tool when it is imported (never from
``import sim_env``): ``sim_env.integrations.torchrl`` (TorchRL), ``sim_env.integrations.supersuit`` (SuperSuit vector
envs). Both share the macro-transition rule of ``sim_env.integrations.macro``."""
