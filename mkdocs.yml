site_name: cocarry
site_description: A MuJoCo testbed for human-multi-robot co-carrying (ACI, whole-body control, PettingZoo)
docs_dir: docs
# The build hooks and the griffe extension are code, not pages; the example scripts are copied as downloads.
exclude_docs: |
  hooks.py
  mathml.py
  griffe_sphinx.py
  pictures.py
# Source links point at files in the repository, relative to each page (no hosting assumed).
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default

nav:
  - Home: index.md
  - Installation: install.md
  - The main job: main-job.md
  - The paper's equations in code: equations.md
  - Using the env: usage.md
  - The batched env: vector.md
  - The agent interface: agent-interface.md
  - Obstacles, contacts and avoidance: obstacles.md
  - The browser viewer: viewer.md
  - Tutorials:
      - tutorials/index.md
      - A research script: tutorials/research-script.md
      - A learned policy for one robot: tutorials/learned-policy.md
      - Training with cocarry-train: tutorials/training.md
      - Multi-agent training on RLlib: tutorials/rllib.md
      - Adding an object rig: tutorials/object-rig.md
      - Adding a path: tutorials/path.md
  - Modelling choices: modelling.md
  - The robots' hardware: hardware.md
  - Architecture: architecture.md
  - Speed: speed.md
  - A GPU path (design): gpu.md
  - API reference:
      - api/index.md
      - "cocarry_env: the env": api/cocarry_env.md
      - "cocarry_env: configs": api/config.md
      - "cocarry_env: the task's rules, the env's parts": api/task.md
      - "cocarry_env: batched env, rollouts, logs": api/episodes.md
      - "cocarry_env: metrics": api/metrics.md
      - "cocarry_env: the path": api/path.md
      - "cocarry_env: path files, led paths": api/path-files.md
      - "cocarry_env: human, motion capture": api/human.md
      - "cocarry_env: sensors, safety": api/sensors.md
      - "cocarry_env: scene, robots": api/scene.md
      - "cocarry_env: robots' hardware": api/hardware.md
      - "cocarry_env: inner loop": api/inner-loop.md
      - "cocarry_env: video, MuJoCo's window": api/viewing.md
      - "cocarry_env.viewing: browser viewer": api/web-viewer.md
      - "cocarry_env.viewing: scene, panels, replay": api/web-viewer-parts.md
      - cocarry_env.world.objects: api/objects.md
      - "controllers: admittance, ACI": api/controllers.md
      - "controllers: policies": api/policies.md
      - "controllers: whole-body control": api/wbc.md
      - "controllers: the CLIK's exact QP": api/wbc-qp.md
      - "benchmarks: the bench": api/benchmarks.md
      - "benchmarks: reports": api/reports.md
      - "benchmarks: claims, lag sweep": api/claims.md
      - "benchmarks: speed": api/speed.md
      - "training: cocarry-train": api/training.md
      - "training: a run's parts": api/training-run.md
      - "training: RLlib": api/rllib.md
      - "training: learner adapter, vec-env adapters": api/vec-env.md

hooks:
  - docs/hooks.py
  # The equations become MathML at build time: the pages load no script and no font.
  - docs/mathml.py
  # The scene pictures, the main job's figures and an episode GIF, drawn by the code.
  - docs/pictures.py

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

extra_css:
  - stylesheets/mathml.css

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            # The docstrings' Sphinx roles become cross-references (docs/griffe_sphinx.py).
            extensions:
              - docs/griffe_sphinx.py:SphinxRoles
            docstring_style: google
            show_source: true
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            merge_init_into_class: true
            show_if_no_docstring: true
            docstring_section_style: table
            docstring_options:
              # the code's Returns sections are prose ("A PathConfig, or None"), not "name: text"
              returns_named_value: false
              # ... and one item, however many lines at one indentation (not one item per line)
              returns_multiple_items: false
              # a prose Returns of a function without a return annotation has no Type cell
              warn_missing_types: false
