# The docs site: the guides in docs/ and an API reference built from the docstrings.
# pip install -e ".[docs]" && mkdocs build --strict   (or `mkdocs serve` to browse)
site_name: agc-vln
site_description: Air-ground collaborative vision-and-language navigation, a simulator and benchmark
repo_url: https://github.com/agc-vln/agc-vln
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  *.py

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - Guides:
      - The environment: env.md
      - The protocol: protocol.md
      - Suites, tasks and towns: suites.md
      - Metrics and the benchmark: metrics.md
      - VLM backends: vlm.md
      - Learning: learning.md
      - Rendering: rendering.md
      - Performance: performance.md
      - Reliability: reliability.md
      - Results: results.md
      - Ablations:
          - ablations/README.md
          - Annotation levels: ablations/annotation/results.md
          - Annotation without pixels in the prompt: ablations/annotation-nocoords/results.md
          - Altitude: ablations/altitude/results.md
          - Traffic density: ablations/traffic/results.md
          - Appearance: ablations/appearance/results.md
  - API reference:
      - api/index.md
      - agc_env:
          - The env: api/env.md
          - Configuration: api/config.md
          - Scenarios and suites: api/scenario.md
          - Gymnasium views: api/gym.md
          - Towns: api/town.md
          - Sensors: api/sensors.md
          - Physics: api/physics.md
          - Frames and seeding: api/frames.md
      - agc_agents:
          - Teams and policies: api/teams.md
          - The method's parts: api/method.md
          - VLM clients: api/vlm.md
          - The benchmark: api/bench.md
          - The command line: api/cli.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            extensions:
              - docs/api/sphinx_roles.py:SphinxRoles
            members_order: source
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            scoped_crossrefs: true
            merge_init_into_class: true
            show_if_no_docstring: true
            filters: ["!^_"]
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
