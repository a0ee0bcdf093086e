site_name: hifics-sim
site_description: A MuJoCo-simulated benchmark for referring grasp synthesis (HiFi-CS protocol, automatic SA/GA)
repo_name: hifics-sim
docs_dir: docs
strict: true
exclude_docs: |
  hooks/
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks/cli_reference.py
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
            separate_signature: true
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
nav:
  - Home: index.md
  - User guide:
      - Environment and episodes: guide/environment.md
      - Benchmark and protocols: guide/benchmark.md
      - Statistics: guide/statistics.md
      - Objects, splits and packs: guide/objects.md
      - Conditions: guide/conditions.md
      - Grasping and planners: guide/grasping.md
      - Grounders: guide/grounders.md
      - Ray clusters: guide/ray.md
  - Reference:
      - Commands: reference/cli.md
      - Output files: reference/output-files.md
      - Python API: reference/api.md
  - Results:
      - Default run: results/default-run.md
      - Grounders compared: results/grounders.md
      - Robustness: results/robustness.md
      - Grasp oracle: results/grasp-oracle.md
      - Performance: results/performance.md
  - Model card: model-card.md
  - Research log: research-log.md
  - Changelog: changelog.md
