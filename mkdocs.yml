# The documentation site (DESIGN.md §1). Build: pip install -e ".[docs]" && mkdocs build --strict
# The CLI, scenario-schema and outputs pages are generated from the code by docs/hooks.py.
site_name: rhc_toolbox
site_description: Receding-horizon formation control of unmanned surface vehicles in ocean currents
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    scheme: default

hooks:
  - docs/hooks.py

exclude_docs: |
  /hooks.py
  /make_figures.py
  __pycache__/

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocs-jupyter:
      execute: true
      allow_errors: false
      include_source: true
      ignore_h1_titles: true
      include: ["notebooks/*.ipynb"]
      cache: false  # always execute: the rendered outputs are those of this build's code
  - mkdocstrings:
      handlers:
        python:
          paths: [build/docs-src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Getting started:
      - getting-started/installation.md
      - getting-started/first-run.md
      - getting-started/outputs.md
      - getting-started/solver-swap.md
  - Concepts:
      - concepts/problem.md
      - concepts/backends.md
      - concepts/currents-and-estimation.md
      - concepts/stability.md
      - concepts/formations.md
      - concepts/studies.md
  - How-to guides:
      - how-to/scenarios.md
      - how-to/reproduce-table1.md
      - how-to/compare-solvers.md
      - how-to/studies.md
      - how-to/gridded-current.md
      - how-to/swarm16.md
      - how-to/add-backend.md
      - how-to/add-estimator.md
      - how-to/check-gains.md
      - User guide: guide.md
  - Reference:
      - Command line: reference/cli.md
      - Scenario files: reference/scenario.md
      - Run outputs: reference/outputs.md
      - API:
          - reference/api/index.md
          - reference/api/config.md
          - reference/api/world.md
          - reference/api/control.md
          - reference/api/estimation.md
          - reference/api/stability.md
          - reference/api/solvers.md
          - reference/api/sim.md
          - reference/api/experiments.md
          - reference/api/plots.md
          - reference/api/scenarios.md
  - Notebooks:
      - notebooks/01_paper_reproduction.ipynb
      - notebooks/02_solver_swap.ipynb
      - notebooks/03_stability_gains.ipynb
      - notebooks/04_current_estimation.ipynb
      - notebooks/05_why_smc_pso_collides.ipynb
      - notebooks/06_solver_families.ipynb
  - Results:
      - results.md
      - paper_study_report.md
      - mechanism/report.md
      - passes/report.md
      - fairness/report.md
      - readings/report.md
      - heading-repair/report.md
      - mechanism-power/report.md
      - hull-speed/report.md
      - safe-ablation/contrasts.md
      - backends/contrasts.md
      - hull/contrasts.md
      - hull-matched/contrasts.md
      - forecast-vortex/contrasts.md
      - forecast-gyre/contrasts.md
  - Design notes: design.md
  - Changelog: changelog.md
