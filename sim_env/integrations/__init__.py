"""Adapters to other people's stacks. Each submodule imports its tool when it is imported (never from
``import sim_env``): ``sim_env.integrations.torchrl`` (TorchRL), ``sim_env.integrations.supersuit`` (SuperSuit vector
envs), ``sim_env.integrations.rllib`` (RLlib), ``sim_env.integrations.benchmarl`` (BenchMARL tasks). The first two
share the macro-transition rule of ``sim_env.integrations.macro``; ``sim_env.integrations.action_mask`` (no tool
needed) turns macro-actions into action masks for per-step learners such as BenchMARL's."""
