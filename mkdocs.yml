# The documentation site: `mkdocs build --strict` (run by .ci/run) or `mkdocs serve`
# (README.md). MkDocs with mkdocstrings rather than Sphinx: the docs are Markdown already
# (GitHub renders the same files), and mkdocstrings reads the docstrings through griffe
# without importing the package. The built-in theme needs nothing from the network.
site_name: gbp_gtsam
site_description: Gaussian belief propagation on GTSAM factor graphs
docs_dir: docs
site_dir: site
strict: true
theme:
  name: mkdocs
  highlightjs: false  # (the theme would load highlight.js from a CDN in the browser)
  navigation_depth: 3
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
exclude_docs: |
  *.py
nav:
  - Home: index.md
  - A newcomer's guide: guide.md
  - GBP as implemented: gbp.md
  - The planning factors: factors.md
  - Adding a factor: adding-a-factor.md
  - Scenarios: scenarios.md
  - The run viewer: viewer.md
  - Robots as processes: runtime.md
  - Reproducing the paper: reproducing.md
  - Benchmarks: benchmarks.md
  - Architecture: architecture.md
  - GTSAM from Python: gtsam-notes.md
  - Results:
      - results/README.md
      - Table I: results/table1/table1.md
      - Communication failure: results/comms_failure/comms_failure.md
      - Communication failure, 600 robots: results/comms_failure_600_exit/comms_failure.md
      - Communication failure, 600 robots, before the exit rule: results/comms_failure_600/comms_failure.md
      - Communication failure, 1,200 robots: results/comms_failure_1200/comms_failure.md
      - Jams under radio failure: results/comms_jam/comms_jam.md
      - RRT* variants: results/rrt_variants/README.md
      - RRT* options: results/rrt_variants/rrt_options.md
      - Factor strengths: results/rrt_variants/config_strengths.md
      - Table I SP on magics' streams: results/streams_sp/streams_sp.md
      - Blurred obstacle potential: results/blurred_field/table.md
      - Blurred potential across a wall: results/blurred_field/profile.md
      - Blurred potential, exit rule and magics' twoway dilation: results/blurred_field/exit_rule/table.md
      - Blurred potentials across a wall (twoway dilation): results/blurred_field/exit_rule/profile.md
      - The junction with magics' horizon: results/junction_horizon/table.md
      - magics' comms-failure circle: results/magics_comms/README.md
      - magics' comms-failure circle, tables: results/magics_comms/table.md
  - API reference:
      - api/index.md
      - Factors: api/factors.md
      - Solvers: api/solvers.md
      - Testing your factors: api/testing.md
      - Lie groups and Gaussians: api/lie.md
      - Scenarios and runs: api/scenarios.md
      - Viewer and plots: api/viewer.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2
