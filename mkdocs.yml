# The documentation site over docs/. Build: pip install -e ".[docs]"; mkdocs build --strict
# (CI builds it so, warnings as errors); mkdocs serve to read it while writing.
site_name: zfwarp
site_description: Immersed-boundary fluid-structure interaction of the zebrafish aortic valve, with NVIDIA Warp kernels
copyright: Copyright (c) 2026, the zfwarp developers (BSD-3-Clause)
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - toc.follow
    - content.code.copy
  palette:
    primary: indigo
  font: false             # the reader's system fonts: the site needs no web font service

# Every docs/*.md page is in the nav below: none is excluded (tests/test_docs_site.py checks it; a
# page left out on purpose goes under not_in_nav with the reason). Not pages: scene.schema.json
# is copied as it is (editors read it; tests/test_scene_docs.py checks it), docs/hooks/ is the
# build's own code.
not_in_nav: ""
exclude_docs: |
  hooks/

hooks:
  - docs/hooks/readme_sections.py

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - attr_list
  - md_in_html
  - admonition

nav:
  - Home: index.md
  - Getting started:
      - Install and the default run: getting_started.md
      - Commands: commands.md
  - Scenes:
      - The valve run and its scenes: valve_run.md
      - Scene file reference: scenes.md
  - Outputs: outputs.md
  - Methods:
      - The fluid solver: fluid.md
      - The immersed boundary: ib.md
      - Structures and their builders: structures.md
      - Building the valve: valve.md
      - Inlet and outlet: boundary.md
  - Validation: validation.md
  - Performance: performance.md
  - Studies and sweeps:
      - Accuracy and stability studies: studies.md
      - Sweeps and calibration: sweeps.md
  - Checkpoints: checkpoints.md
  - Architecture: architecture.md
