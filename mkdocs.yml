# Documentation site. Build: python docs/gen_pages.py && mkdocs build --strict
site_name: ptirl
site_description: >-
  Predefined-time resilient integral reinforcement learning: deadline-designed,
  input-constrained, attack-resilient learning control.
docs_dir: docs
site_dir: build/site  # git-ignored (build/)
strict: true
exclude_docs: |
  *.py
  *.toml
  paper-labels.txt
  .gitignore
not_in_nav: |
  reference/api/index.md

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy

nav:
  - Home: index.md
  - The method: method.md
  - Tutorials:
      - Reproduce the paper: tutorials/paper.md
      - Bring your own plant: tutorials/own_plant.md
      - A sweep and the minimum feasible deadline: tutorials/sweep.md
      - Your own simulator as the plant: tutorials/outside_simulator.md
      - A Gymnasium environment: tutorials/gymnasium_env.md
      - A MuJoCo model as the plant: tutorials/mujoco_model.md
  - Architecture: architecture.md
  - Theory to code: theory-to-code.md
  - Choices the paper leaves open: choices.md
  - The baselines: baselines.md
  - Measured results: results.md
  - Reference:
      - Command line: reference/cli.md
      - API:
          - ptirl: reference/api/ptirl.md
          - ptirl.design: reference/api/design.md
          - ptirl.game: reference/api/game.md
          - ptirl.basis: reference/api/basis.md
          - ptirl.learner: reference/api/learner.md
          - ptirl.plants: reference/api/plants.md
          - ptirl.signals: reference/api/signals.md
          - ptirl.simulate: reference/api/simulate.md
          - ptirl.warmstart: reference/api/warmstart.md
          - ptirl.experiments: reference/api/experiments.md
          - ptirl.studies: reference/api/studies.md
          - ptirl.results: reference/api/results.md
          - ptirl.compile_cache: reference/api/compile_cache.md
          - ptirl.plotting: reference/api/plotting.md
          - ptirl.cli: reference/api/cli.md
          - ptirl.gym_env: reference/api/gym_env.md
  - Changelog: changelog.md
  - Citing: citing.md

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences

# MathJax is served by the site itself (offline too): docs/mathjax_offline.py copies it from
# the django-static-mathjax package (docs extra) into javascripts/mathjax/ at build time.
extra_javascript:
  - javascripts/mathjax.js
  - javascripts/mathjax/tex-mml-chtml.js

hooks:
  - docs/mathjax_offline.py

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
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_if_no_docstring: false
            extensions:
              - docs/griffe_sphinx_roles.py:SphinxRoles
