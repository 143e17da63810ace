site_name: spermtrack
site_description: 3D sperm-tracking analysis — path modes, spinning-top head rotation, waveform-asymmetry inference, 2D vs 3D CASA
edit_uri: ""
strict: true
docs_dir: docs
exclude_docs: |
  CONTRACTS.md

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            docstring_options:
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true

validation:
  omitted_files: warn
  absolute_links: info
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Your own 3D tracks: tutorials/own-tracks.md
      - A SpermQ-MF recording, end to end: flagellar-beat.md
      - Conditioning real recordings, species presets: real-recordings-conditioning.md
      - A lookup table for your species and waveform: tutorials/lookup-table.md
      - The Python API, notebook style: tutorials/python-api.md
      - Visualisation: tutorials/visualisation.md
  - Guides:
      - Command line: command-line.md
      - Simulator: simulator.md
      - Calibration and error model: calibration.md
      - Reliability: reliability.md
      - Large data sets and clusters: scale.md
      - File formats: file-formats.md
  - Methods: methods.md
  - Accuracy: accuracy.md
  - Performance: performance.md
  - Gallery: gallery.md
  - API reference:
      - api/index.md
      - spermtrack: api/spermtrack.md
      - spermtrack.io: api/io.md
      - spermtrack.observables: api/observables.md
      - spermtrack.classify: api/classify.md
      - spermtrack.casa: api/casa.md
      - spermtrack.conditioning, species: api/conditioning.md
      - spermtrack.beat: api/beat.md
      - spermtrack.lut: api/lut.md
      - spermtrack.viz: api/viz.md
      - sim: api/sim.md
  - Development: development.md
  - Changelog: changelog.md
