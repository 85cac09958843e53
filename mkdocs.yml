site_name: iiwa-reach
site_description: Gymnasium envs of torque-controlled arms in PyBullet, with the report's analytic controllers.
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks.py
  commands.txt
  robustness/results.json
  robustness/table.md
  robustness/agents/results.json
  robustness/agents/table.md
theme:
  name: readthedocs
hooks:
  - docs/hooks.py
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The environment: environment.md
  - Baselines: baselines.md
  - Agents: agents.md
  - Arms: arms.md
  - Robustness: robustness.md
  - Scenes: scenes.md
  - Robots: robot.md
  - Scale: scale.md
  - Viewer: viewer.md
  - Benchmarks: benchmarks.md
  - API reference: reference.md
  - Changelog: changelog.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
validation:
  nav:
    omitted_files: warn
  links:
    not_found: warn
    anchors: warn
