site_name: plantwise
site_description: Identification and model management of large interconnected plants
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: [__all__, source]
            merge_init_into_class: true
            filters: ["!^_"]

nav:
  - Home: index.md
  - Workflow: workflow.md
  - Command line: cli.md
  - Architecture: architecture.md
  - Capabilities:
      - "Foundation: data, models, least squares": foundation.md
      - Subspace identification at plant scale: subspace.md
      - Subspace identification on DaISy: subspace_daisy.md
      - "Prediction-error methods: OE, ARMAX, BJ": pem.md
      - Merging models of one unit: merging.md
      - Uncertainty of interconnected models: uncertainty.md
      - Subspace identification with priors (P4SID): p4sid.md
      - Grey-box identification: greybox.md
      - Reduction of parallel units: reduction.md
      - LQID experiment design: lqid.md
      - Cascade systems: cascade.md
      - Least-costly input design: input_design.md
      - Fault detection and isolation: fault_detection.md
      - "Historian data, feedback and dead time": historian.md
  - API reference:
      - plantwise.data: api/data.md
      - plantwise.models: api/models.md
      - plantwise.identify: api/identify.md
      - plantwise.linalg: api/linalg.md
      - plantwise.plant: api/plant.md
      - plantwise.store: api/store.md
      - plantwise.combine: api/combine.md
      - plantwise.reduce: api/reduce.md
      - plantwise.design: api/design.md
      - plantwise.detect: api/detect.md
      - plantwise.workflows: api/workflows.md
      - plantwise.report: api/report.md
      - plantwise.errors: api/errors.md
