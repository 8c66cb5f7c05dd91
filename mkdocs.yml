site_name: combviz
site_description: Micro-dynamics, contact and Archard wear of gas-turbine combustor assemblies
docs_dir: docs
site_dir: site
use_directory_urls: false
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
extra_css:
  - _static/wide.css
exclude_docs: |
  _gen/
  tutorial/*.toml
hooks:
  - docs/_gen/reference.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - tables
  - attr_list
  - admonition
  - toc:
      permalink: true
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: false
            heading_level: 2
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorial, your own assembly: tutorial.md
  - Guide:
      - Commands: commands.md
      - Conventions: conventions.md
      - Design files: design-files.md
      - Sessions: sessions.md
      - The MS9E and MS9E-U combustors: combustor.md
      - Calibration: calibration.md
      - Test correlation (combviz correlate): correlation.md
      - Life and inspection interval: life.md
      - The verdict and its validity flags: verdict.md
      - Outputs: outputs.md
      - Reports: reports.md
      - Wear maps: wear-maps.md
      - The browser app (combviz serve): viewer.md
      - Recordings and replay: replay.md
      - Modes (combviz modes): modes.md
      - Studies on Dask: studies.md
      - Frequency sweeps of wear: frequency-sweep.md
      - Prediction bands (--ensemble): ensemble.md
      - Design-change attribution: attribution.md
      - Speed: speed.md
  - Reference:
      - Design file: reference/design-file.md
      - Session file: reference/session-file.md
      - Combustor template: reference/combustor-template.md
      - Command line: reference/cli.md
      - Limits: reference/limits.md
      - Python API: reference/api.md
  - Verification: verification.md
  - Mutation score: mutation.md
  - Development: development.md
