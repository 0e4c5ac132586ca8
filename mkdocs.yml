site_name: ddmpc
site_description: Model predictive control for differential-drive robots
strict: true
docs_dir: docs
site_dir: out/site

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

hooks:
  - docs/hooks/gen_ros_params.py
  - docs/hooks/gen_cli.py
  - docs/hooks/gen_results.py
  - docs/hooks/sphinx_roles.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_submodules: true
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

not_in_nav: |
  hooks/

nav:
  - Home: index.md
  - Tutorials:
      - The first tracking loop: tutorials/first-tracking-loop.md
      - Navigating a map: tutorials/navigation.md
      - The tutorial's observations (ddmpc study): tutorials/study.md
  - How-to guides:
      - ROS 2 on a pip-only machine: how-to/ros2.md
      - ddmpc in place of Nav2's controller server: how-to/nav2.md
      - Bags and the live Foxglove view: how-to/bags-and-foxglove.md
      - Navigation with the laser: how-to/navigation-laser.md
      - Physics (MuJoCo): how-to/physics.md
      - Monte Carlo sweeps on Dask: how-to/sweeps.md
      - Adding a controller: how-to/adding-a-controller.md
      - Weight tuning: how-to/tuning.md
      - Running the benchmarks: how-to/benchmarks.md
      - Running the tests: how-to/tests.md
  - Reference:
      - Command line: reference/cli.md
      - Scenario files: reference/scenarios.md
      - Run metrics: reference/metrics.md
      - ROS 2 parameters: reference/ros-parameters.md
      - API:
          - ddmpc (config, runner, metrics): reference/api/core.md
          - ddmpc.model: reference/api/model.md
          - ddmpc.reference: reference/api/reference.md
          - ddmpc.control: reference/api/control.md
          - ddmpc.sim: reference/api/sim.md
          - ddmpc.planning: reference/api/planning.md
          - ddmpc.perception: reference/api/perception.md
          - ddmpc.navigation: reference/api/navigation.md
          - ddmpc.evaluation: reference/api/evaluation.md
          - ddmpc.bench: reference/api/bench.md
          - ddmpc.envs: reference/api/envs.md
          - ddmpc.adapters: reference/api/adapters.md
  - Explanation:
      - The controller contract: explanation/controller-contract.md
      - The lifted linear MPC: explanation/lmpc.md
      - NMPC and the real-time iteration: explanation/nmpc.md
      - One navigation stack: explanation/navigation-stack.md
      - Things that move: explanation/moving-obstacles.md
      - Bad input and faults: explanation/faults.md
      - Limits and choices: explanation/limits.md
  - Results:
      - Tracking benchmarks: results/tracking.md
      - Navigation benchmarks: results/navigation.md
      - BARN with the laser: results/navigation-laser.md
      - BARN in physics: results/barn-physics.md
      - DynaBARN (things that move): results/dynabarn.md
      - Soak: results/soak.md
