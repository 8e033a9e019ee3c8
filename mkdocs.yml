site_name: jaxmpc
site_description: Data-driven economic NMPC by cost-function identification, in JAX
docs_dir: docs
strict: true
# Screenshots of the site itself (python -m reports.screenshots), not pages' figures.
exclude_docs: |
  screenshots/
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
extra_css:
  - stylesheets/extra.css
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - The CSTR: cstr.md
  - Tutorials:
      - Your own plant: tutorials/own-plant.md
      - A recording and a LiveController: tutorials/live.md
      - Beyond the steady optimum: tutorials/beyond-steady.md
      - Many scenarios across devices and hosts: tutorials/scale.md
  - Reference:
      - Configs: reference/config.md
      - Configs and outputs: configs-and-outputs.md
      - Command line: reference/cli.md
      - API:
          - reference/api/index.md
          - reference/api/foundations.md
          - reference/api/plants-and-data.md
          - reference/api/learning-and-search.md
          - reference/api/controllers.md
          - reference/api/experiment.md
      - Layout: layout.md
  - Results: results.md
  - Studies:
      - Beyond the steady optimum: studies/beyond-steady.md
      - Plants nobody tuned: studies/plant-family.md
      - Against the peers: studies/peers.md
      - A fair rematch: studies/rematch.md
      - Scored on held-out time, deployed on all rows: studies/honest-fit.md
  - Benchmarks: benchmarks.md
