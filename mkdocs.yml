# The manual: `mkdocs serve` (http://127.0.0.1:8000) or `mkdocs build --strict` (into site/).
# tests/test_docs.py builds it strictly and runs every code block of its pages.
site_name: tactilegcn
site_description: A reproducible pipeline for TactileGCN (IJCNN 2019), grasp stability from tactile graphs
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks/
theme:
  name: material
  font: false            # no web fonts: the site reads offline
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks/reports.py  # reports/figures/*.png into the site, so pages show the report's figures
markdown_extensions:
  - admonition
  - tables
  - attr_list
  - toc:
      permalink: true
  - pymdownx.superfences:
      custom_fences:       # ```mermaid blocks drawn as diagrams (Mermaid's script, online)
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
  - pymdownx.details
  - pymdownx.snippets:     # `--8<-- "reports/tables/x.md"`: numbers from results, never typed
      base_path: ["."]
      check_paths: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Reproduce the paper: reproduce.md
  - Run sweeps: sweeps.md
  - Browse MLflow: mlflow.md
  - The trained model and serving: serving.md
  - A new recording session: new-session.md
  - Failures and resuming: failures.md
  - Scaling out: scaling-out.md
  - Extending: extending.md
  - Configuration reference: configuration.md
  - Layout: layout.md
  - Benchmarks: benchmarks.md
  - Development and tests: development.md
