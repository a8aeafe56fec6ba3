site_name: Spatial Intention Maps
site_description: A PettingZoo env of multi-robot mobile manipulation with asynchronous macro-actions, and a TorchRL learner
repo_url: https://github.com/spatial-intention-maps/spatial-intention-maps
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Installation: installation.md
  - Quickstart: quickstart.md
  - Environments:
      - Foraging: envs/foraging.md
      - Search and rescue: envs/rescue.md
      - Layouts: layouts.md
      - Observation channels: observations.md
      - Step semantics: step_semantics.md
      - Intentions over a real radio: communication.md
  - Learning:
      - The learner: learner.md
      - Recipes: recipes.md
      - Reproducing the paper: reproduction.md
      - On a Ray cluster: cluster.md
      - Inspecting in the browser: inspector.md
  - Ecosystem: ecosystem.md
  - Real robots: real_robots.md
  - Extending: extending.md
  - Benchmarks: benchmarks.md
  - Behaviour the package relies on: behaviour.md
  - Differences from the reference: differences.md
  - API reference:
      - sim_env: api/sim_env.md
      - marl_agents: api/marl_agents.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            show_if_no_docstring: false
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
exclude_docs: |
  gen_images.py
