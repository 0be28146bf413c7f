site_name: cyberfree
site_description: Algorithmic design of embodied intelligence for robots without a processor
docs_dir: docs
site_dir: site
# file:// pages work (the site opens from disk, and the tests open it so)
use_directory_urls: false
# the build's own code (a hook and a griffe extension), not pages
exclude_docs: |
  _ext/
hooks:
  - docs/_ext/hooks.py

theme:
  name: material
  font: false          # no web fonts: the site builds and renders offline
  features:
    - navigation.sections
    - toc.follow

nav:
  - Home: index.md
  - Method: method.md
  - Exploring a design space: explore.md
  - Write your own cell: models.md
  - Reinforcement learning: rl.md
  - API reference:
      - Overview: api/index.md
      - Scenarios: api/scenario.md
      - Simulation and controllers: api/simulation.md
      - Policies: api/policies.md
      - Sensors and regions: api/sensors.md
      - Metrics: api/metrics.md
      - Synthesis and design: api/synthesis.md
      - Reproduction and benchmark: api/pipeline.md
      - Hardware and fabrication: api/hardware.md
      - Design-space exploration: api/explore.md
      - A noisy world: api/noise.md
      - Cell models: api/models.md
      - Gymnasium environments: api/gym.md

# strict builds fail on any of these: a broken link or anchor, a page missing from the nav
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true

plugins:
  - search
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/_ext/sphinx_roles.py:SphinxRoles
            docstring_style: numpy
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            heading_level: 2
